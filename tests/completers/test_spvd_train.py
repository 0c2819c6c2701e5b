"""SPVD training recipe: EMA, condition dropout and guidance, loss weights, validation log."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from _spvd_quick import QUICK_RECIPE, TINY, BallSource, Killed
from tactilekit_plugins.completers.spvd import SPVDCompleter
from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint
from tactilekit_plugins.completers.spvd.diffusion import (
    Schedule,
    ddim_sample,
    loss_weights,
    training_loss,
)
from tactilekit_plugins.completers.spvd.model import SPVDUNet, empty_condition
from tactilekit_plugins.completers.spvd.train import (
    BEST,
    ConcatSource,
    TrainOptions,
    collate,
    drop_condition,
    make_example,
    train,
)

from tactilekit.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
QUICK = dict(QUICK_RECIPE, log_every=1, val_samples=4, val_chamfer_samples=2, val_steps=3)


def state(model):
    return {k: v.clone() for k, v in model.state_dict().items()}


def log_of(path):
    return [json.loads(s) for s in path.read_text().splitlines()]


def test_ema_is_saved_and_is_what_the_completer_samples(tmp_path):
    opts = TrainOptions(ema_decay=0.9, val_every=0, **QUICK)
    res = train(BallSource(), tmp_path, steps=12, batch_size=2, lr=3e-3, config=TINY, options=opts)
    last = load_checkpoint(res.last_path, with_optimizer=True)
    shipped = load_checkpoint(res.model_path)
    torch.manual_seed(0)
    init = state(SPVDUNet(TINY))  # train() draws its initial weights from the seed alike
    raw = state(last.model)
    assert last.ema_state is not None and last.optimizer_state is not None
    moved = 0
    for k, v in shipped.model.state_dict().items():
        assert torch.equal(v, last.ema_state[k]), k  # model.safetensors holds the EMA
        if not torch.equal(raw[k], init[k]):
            moved += 1
            # the average lies between the initial and the trained weights, off both
            assert not torch.equal(v, raw[k]) and not torch.equal(v, init[k]), k
    assert moved > 0
    completer = SPVDCompleter(res.model_path, device="cpu")
    for k, v in completer.model.state_dict().items():
        assert torch.equal(v, last.ema_state[k]), k
    assert json.loads(shipped.metadata["extra"])["weights"] == "ema"


def test_no_ema_ships_the_training_weights(tmp_path):
    opts = TrainOptions(ema_decay=0.0, val_every=0, **QUICK)
    res = train(BallSource(), tmp_path, steps=3, batch_size=2, config=TINY, options=opts)
    last = load_checkpoint(res.last_path, with_optimizer=True)
    assert last.ema_state is None
    for k, v in load_checkpoint(res.model_path).model.state_dict().items():
        assert torch.equal(v, last.model.state_dict()[k]), k


def test_a_killed_run_resumes_the_same_curve_with_ema_and_optimizer(tmp_path):
    opts = TrainOptions(ema_decay=0.9, cond_drop=0.5, val_every=3, **dict(QUICK, save_every=2))
    kw = dict(steps=7, batch_size=2, lr=2e-3, config=TINY, options=opts, seed=5)
    train(BallSource(), tmp_path / "a", **kw)

    def kill_at_5(info):  # dies after step 5: the last save was at 4
        if info.get("step") == 5:
            raise Killed

    with pytest.raises(Killed):
        train(BallSource(), tmp_path / "b", progress=kill_at_5, **kw)
    resumed = train(BallSource(), tmp_path / "b", **kw)
    assert resumed.finished and resumed.history[0]["event"] == "resume"
    assert resumed.history[0]["step"] == 4
    for name in ("model.safetensors", "last.safetensors"):
        a = load_checkpoint(tmp_path / "a" / name, with_optimizer=True)
        b = load_checkpoint(tmp_path / "b" / name, with_optimizer=True)
        for k, v in a.model.state_dict().items():
            assert torch.allclose(v, b.model.state_dict()[k], atol=1e-6), (name, k)
    # the logged curve: the resumed run repeats step 5 and ends on the same numbers
    la = {r["step"]: r for r in log_of(tmp_path / "a" / "train.jsonl") if "loss" in r}
    lb = [r for r in log_of(tmp_path / "b" / "train.jsonl") if "loss" in r]
    assert [r["step"] for r in lb] == [1, 2, 3, 4, 5, 5, 6, 7]
    for r in lb:
        assert r["loss"] == pytest.approx(la[r["step"]]["loss"], rel=1e-5), r["step"]
    for s in (3, 6, 7):
        rb = next(r for r in lb if r["step"] == s)
        assert rb["val_chamfer_mm"] == pytest.approx(la[s]["val_chamfer_mm"], rel=1e-4)
    times = [r["time"] for r in lb]
    assert times[-1] > times[0]


def test_validation_log_has_loss_chamfer_and_compute_and_keeps_the_best(tmp_path):
    opts = TrainOptions(val_every=4, **QUICK)
    res = train(BallSource(), tmp_path, steps=8, batch_size=2, lr=3e-3, config=TINY, options=opts)
    recs = log_of(res.log_path)
    vals = [r for r in recs if "val_chamfer_mm" in r]
    assert [r["step"] for r in vals] == [0, 4, 8]  # at the start, then every val_every
    for r in vals:
        assert r["val_loss"] > 0 and r["val_loss_eps"] > 0 and r["val_chamfer_mm"] > 0
        assert r["samples"] == 2 * r["step"] and r["wall"] > 1.7e9 and r["time"] >= 0
        assert math.isfinite(r["val_loss_raw"])
    assert res.val_chamfer_mm == vals[-1]["val_chamfer_mm"]
    best = min(vals, key=lambda r: r["val_chamfer_mm"])
    assert load_checkpoint(tmp_path / BEST).step == best["step"]
    # the plotting script reads the log and writes a PNG
    spec = importlib.util.spec_from_file_location(
        "plot_train_curve", ROOT / "scripts" / "plot_train_curve.py"
    )
    plotting = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plotting)
    png = plotting.plot(plotting.read_log(res.log_path), tmp_path / "curve.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_dropped_contacts_leave_the_other_samples_alone_and_train():
    torch.manual_seed(0)
    model = SPVDUNet(TINY).eval()
    src = BallSource()
    opts = TrainOptions(**QUICK)
    rng = np.random.default_rng(0)
    exs = [make_example(src.cloud, src.points, rng, opts) for _ in range(2)]
    x0, cp, cn, cb = collate(exs, "cpu")
    dcp, dcn, dcb = drop_condition(cp, cn, cb, np.array([False, True]))
    assert len(dcp) == len(exs[0][1]) and (dcb == 0).all()
    t = torch.tensor([300, 300])
    with torch.no_grad():
        full = model(x0, t, cp, cn, cb)
        dropped = model(x0, t, dcp, dcn, dcb)
        alone = model(x0[1:], t[1:], *empty_condition())
    assert torch.allclose(full[0], dropped[0], atol=1e-5)  # sample 0 keeps its contacts
    assert not torch.allclose(full[1], dropped[1], atol=1e-4)  # sample 1 lost its own
    assert torch.allclose(dropped[1], alone[0], atol=1e-5)  # = the unconditional input
    same = drop_condition(cp, cn, cb, np.array([False, False]))
    assert same[0] is cp


def test_guidance_combines_the_two_predictions():
    sched = Schedule()
    shape = (2, 16, 3)

    def run(guidance, cond, uncond=None):
        return ddim_sample(
            cond,
            sched,
            shape,
            steps=4,
            generator=torch.Generator().manual_seed(0),
            guidance=guidance,
            uncond=uncond,
        )

    def c(x, t):
        return 0.5 * x + 0.1

    def u(x, t):
        return 0.3 * x

    def mixed(x, t):  # eps_u + 2.5 (eps_c - eps_u), by hand
        return u(x, t) + 2.5 * (c(x, t) - u(x, t))

    assert torch.allclose(run(2.5, c, u), run(1.0, mixed), atol=1e-5)
    assert torch.equal(run(1.0, c, u), run(1.0, c))  # w = 1: the conditional alone
    with pytest.raises(ValueError, match="unconditional"):
        run(2.0, c)


def test_guided_sampling_runs_on_a_model_without_a_null_embedding():
    torch.manual_seed(0)
    model = SPVDUNet(TINY).eval()
    src = BallSource()
    _x0, cp, cn, cb = collate(
        [make_example(src.cloud, src.points, np.random.default_rng(0), TrainOptions(**QUICK))],
        "cpu",
    )
    none = empty_condition()

    def run(w):
        return ddim_sample(
            lambda x, t: model(x, t, cp, cn, cb),
            Schedule(),
            (1, 64, 3),
            steps=3,
            generator=torch.Generator().manual_seed(1),
            clip_x0=8.0,
            guidance=w,
            uncond=lambda x, t: model(x, t, *none),
        )

    a, b = run(1.0), run(3.0)
    assert torch.isfinite(b).all() and not torch.allclose(a, b)


def test_loss_weights_match_the_model_preconditioning_and_min_snr():
    sched = Schedule()
    t = torch.arange(0, 1000, 37)
    ab = sched.alphas_cumprod[t]
    snr = ab / (1 - ab)
    ms = loss_weights(sched, t, "min-snr", gamma=5.0)
    assert torch.allclose(ms, torch.minimum(snr, torch.tensor(5.0)) / snr)
    assert (ms <= 1).all() and ms[-1] == 1.0 and ms[0] < 0.01
    # "edm": the eps MSE divided by c_out^2 is the MSE of the network's own output F
    model = SPVDUNet(TINY)
    edm = loss_weights(sched, t, "edm", sigma_data=TINY.sigma_data)
    assert torch.allclose(edm, 1.0 / model.c_out[t].double() ** 2, rtol=1e-5)
    assert torch.equal(loss_weights(sched, t), torch.ones_like(ab))
    with pytest.raises(ValueError):
        loss_weights(sched, t, "edm")
    # the weighted loss is the plain one times the weight, per sample
    x0 = torch.randn(3, 32, 3)

    def denoise(x, tt):
        return 0.5 * x

    g = [torch.Generator().manual_seed(0) for _ in range(3)]
    plain = training_loss(denoise, sched, x0, generator=g[0])
    tt = torch.randint(0, 1000, (3,), generator=g[1])
    noise = torch.randn(x0.shape, generator=g[1])
    per = ((0.5 * sched.q_sample(x0, tt, noise) - noise) ** 2).mean(dim=(1, 2))
    assert plain == pytest.approx(float(per.mean()), rel=1e-5)
    weighted = training_loss(denoise, sched, x0, generator=g[2], weighting="min-snr")
    w = loss_weights(sched, tt, "min-snr")
    assert weighted == pytest.approx(float((w * per).mean()), rel=1e-5)


def test_an_old_training_checkpoint_without_ema_resumes(tmp_path):
    torch.manual_seed(0)
    model = SPVDUNet(TINY)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    save_checkpoint(tmp_path / "last.safetensors", model, lam=1.0, step=2, optimizer=opt)
    opts = TrainOptions(val_every=0, **QUICK)
    res = train(BallSource(), tmp_path, steps=4, batch_size=2, config=TINY, options=opts)
    assert res.step == 4 and res.history[0]["event"] == "resume"
    assert load_checkpoint(res.last_path, with_optimizer=True).ema_state is not None


def test_concatenated_sources_and_bad_options():
    a, b = BallSource(3), BallSource(5)
    cat = ConcatSource([a, b])
    assert len(cat) == 8
    assert cat.get(7, np.random.default_rng(0))[0] is b.cloud
    for bad in (dict(loss_weight="l1"), dict(cond_drop=1.0), dict(ema_decay=1.0)):
        with pytest.raises(InputError):
            train(BallSource(), "/nonexistent/never", steps=1, options=TrainOptions(**bad))


def test_the_noise_start_weights_and_their_distilled_student_load_and_sample_from_noise():
    teacher_path = ROOT / "plugins/completers/spvd/weights/spvd-noise-teacher.safetensors"
    path = ROOT / "plugins/completers/spvd/weights/spvd-noise.safetensors"
    if not (path.is_file() and teacher_path.is_file()):
        pytest.skip("no noise-start weights in this checkout")
    from tactilekit.testing import check_completer

    teacher = SPVDCompleter(teacher_path, device="cpu")
    # The long run's EMA weights (with the global contact code), sampled the paper's way
    # from noise: 6 DPM-Solver++(2M) steps, no guidance.
    assert teacher.prior_name is None and teacher.steps == 6
    assert teacher.solver == "dpm++2m" and teacher.guidance == 1.0
    assert teacher.config.global_dim > 0
    extra = json.loads(load_checkpoint(teacher_path).metadata["extra"])
    # Each session's run restarts its step count from the committed weights (runs/ does
    # not outlive a checkout); the training time is carried over and adds up.
    assert extra["weights"] == "ema" and extra["train_time"] >= 3 * 3600
    # What ships as spvd-noise: that teacher distilled into one network call, sampled on
    # the grid and with the pull it was trained and measured with.
    completer = SPVDCompleter(path, device="cpu")
    assert completer.prior_name is None and completer.steps == 1
    assert completer.solver == "dpm++2m" and completer.spacing == "quadratic"
    assert completer.config.to_json() == teacher.config.to_json()
    sampler = load_checkpoint(path).sampler
    assert sampler["distilled_from"] == teacher_path.name and sampler["teacher_steps"] == 6
    assert json.loads(load_checkpoint(path).metadata["extra"])["train_time"] > extra["train_time"]
    check_completer(completer, n_points=256)
