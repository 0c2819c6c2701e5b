"""The spvd completer: conformance, determinism, invariance, errors, checkpoints, training."""

import json
import time

import numpy as np
import pytest
import torch
from _spvd_quick import QUICK_RECIPE, TINY, BallSource, Killed
from tactilekit_plugins.completers.spvd import DEFAULT_CHECKPOINT, SPVDCompleter
from tactilekit_plugins.completers.spvd.checkpoint import (
    load_checkpoint,
    save_checkpoint,
)
from tactilekit_plugins.completers.spvd.diffusion import Schedule
from tactilekit_plugins.completers.spvd.model import SPVDConfig, SPVDUNet
from tactilekit_plugins.completers.spvd.preprocess import estimate_normals
from tactilekit_plugins.completers.spvd.synthetic import SyntheticSource
from tactilekit_plugins.completers.spvd.train import TrainOptions, collate, make_example, train

from tactilekit.errors import CheckpointError, InputError
from tactilekit.interfaces import Completer
from tactilekit.plugins import create
from tactilekit.testing import check_completer, sphere_patch_cloud
from tactilekit.types import Belief, TactileCloud


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    """A random-weight tiny model, sampling with 4 DDIM steps."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("spvd") / "tiny.safetensors"
    save_checkpoint(path, SPVDUNet(TINY), lam=1.0, step=0, sampler={"steps": 4, "clip_x0": 8.0})
    return path


@pytest.fixture(scope="module")
def completer(tiny_ckpt):
    return SPVDCompleter(tiny_ckpt, device="cpu")


def cloud_from(points, normals=None):
    points = np.asarray(points, float)
    n = len(points)
    return TactileCloud(
        points=points,
        normals=np.zeros((n, 3)) if normals is None else normals,
        pressure=np.ones(n),
        sensor_ids=np.zeros(n, np.int32),
        taxel_ids=np.zeros(n, np.int32),
        interaction=np.zeros(n, np.int32),
        time=np.zeros(n),
    )


def test_conformance(completer):
    check_completer(completer)


def test_registered_and_created_through_the_registry(tiny_ckpt):
    c = create("completer", "spvd", checkpoint=tiny_ckpt, steps=2, device="cpu")
    assert isinstance(c, SPVDCompleter) and c.steps == 2


@pytest.mark.skipif(DEFAULT_CHECKPOINT.exists(), reason="shipped weights are present")
def test_missing_shipped_weights_is_a_clear_checkpoint_error():
    with pytest.raises(CheckpointError, match="shipped SPVD weights"):
        SPVDCompleter()


def test_same_seed_same_output_and_samples_batched(completer):
    cloud = sphere_patch_cloud(np.random.default_rng(1))
    a = completer.complete(cloud, n_points=300, rng=np.random.default_rng(7))
    b = completer.complete(cloud, n_points=300, rng=np.random.default_rng(7))
    c = completer.complete(cloud, n_points=300, rng=np.random.default_rng(8))
    assert np.array_equal(a.points, b.points)
    assert not np.allclose(a.points, c.points)
    s = completer.complete(cloud, n_points=300, n_samples=3, rng=np.random.default_rng(7))
    assert s.samples.shape == (3, 300, 3)
    assert np.array_equal(s.points, s.samples[0])
    # samples differ from one another, and the first is the n_samples=1 result
    assert not np.allclose(s.samples[0], s.samples[1])
    assert np.allclose(s.samples[0], a.points, atol=1e-5)
    # The checkpoint's 4 DDIM steps are 2 of the default DPM-Solver++(2M).
    assert s.info["steps"] == 2 and s.info["solver"] == "dpm++2m" and s.info["time_s"] > 0


def test_output_never_contains_an_input_point(completer):
    cloud = sphere_patch_cloud(np.random.default_rng(2))
    out = completer.complete(cloud, n_points=512, rng=np.random.default_rng(0)).points
    d = np.linalg.norm(out[:, None, :] - cloud.points[None, :, :], axis=2)
    assert d.min() > 0.0


def test_translation_and_scale_move_the_output_alike(completer):
    cloud = sphere_patch_cloud(np.random.default_rng(3))
    shift, factor = np.array([-0.4, 1.25, 0.5]), 3.0
    moved = cloud_from(cloud.points * factor + shift, cloud.normals)
    a = completer.complete(cloud, n_points=400, rng=np.random.default_rng(5))
    b = completer.complete(moved, n_points=400, rng=np.random.default_rng(5))
    na, nb = a.info["normalization"], b.info["normalization"]
    assert np.isclose(nb["scale"], factor * na["scale"])
    norm_a = (a.points - na["mean"]) / na["scale"]
    norm_b = (b.points - nb["mean"]) / nb["scale"]
    assert np.allclose(norm_a, norm_b, atol=1e-5)
    assert np.allclose(b.points, a.points * factor + shift, atol=1e-5 * factor * na["scale"])


def test_belief_normals_and_missing_input_normals(completer):
    cloud = sphere_patch_cloud(np.random.default_rng(4))
    bare = cloud_from(cloud.points)  # all-zero normals: estimated, no warning
    with_normals = completer.complete(cloud, n_points=256, rng=np.random.default_rng(0))
    without = completer.complete(bare, n_points=256, rng=np.random.default_rng(0))
    for b in (with_normals, without):
        assert np.allclose(np.linalg.norm(b.normals, axis=1), 1.0)


def test_estimated_normals_point_outward_on_a_sphere():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    n = estimate_normals(0.05 * u + [1.0, 2.0, 3.0])
    assert np.mean(np.sum(n * u, axis=1) > 0.95) > 0.98
    # degenerate: two points, collinear points: unit vectors, no warnings
    with np.errstate(all="raise"):
        for pts in ([[0, 0, 0], [0.01, 0, 0]], [[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]]):
            assert np.allclose(np.linalg.norm(estimate_normals(np.array(pts, float)), axis=1), 1)


BAD_CLOUDS = {
    "empty": (TactileCloud(), "empty"),
    "single": (cloud_from([[0.1, 0.2, 0.3]]), "single contact"),
    "nan": (cloud_from([[0.1, 0.2, 0.3], [np.nan, 0, 0], [0, 0, 0.01]]), "NaN"),
    "inf": (cloud_from([[0.1, 0.2, 0.3], [np.inf, 0, 0], [0, 0, 0.01]]), "NaN or infinite"),
    "nan-normals": (
        cloud_from([[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], np.full((3, 3), np.nan)),
        "normal",
    ),
    "duplicates": (cloud_from(np.tile([[0.1, 0.2, 0.3]], (20, 1))), "same point"),
    "huge": (cloud_from([[0, 0, 0], [6.0, 0, 0], [0, 1, 0]]), "metres"),
    "tiny": (cloud_from([[0, 0, 0], [2e-4, 0, 0], [0, 3e-4, 0]]), "under 1 mm"),
}


@pytest.mark.parametrize("case", sorted(BAD_CLOUDS))
def test_bad_clouds_are_input_errors(completer, case):
    cloud, words = BAD_CLOUDS[case]
    with pytest.raises(InputError, match=words) as info:
        completer.complete(cloud, n_points=64)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "kwargs", [{"n_points": 0}, {"n_points": 2.5}, {"n_points": True}, {"n_samples": 0}]
)
def test_bad_counts_are_input_errors(completer, kwargs):
    with pytest.raises(InputError):
        completer.complete(sphere_patch_cloud(), **kwargs)


def test_bad_sampler_settings_are_input_errors(tiny_ckpt):
    with pytest.raises(InputError, match="steps must be"):
        SPVDCompleter(tiny_ckpt, steps=0)
    with pytest.raises(InputError, match="eta"):
        SPVDCompleter(tiny_ckpt, eta=2.0)
    with pytest.raises(InputError, match="device"):
        SPVDCompleter(tiny_ckpt, device="not-a-device")
    with pytest.raises(InputError, match="prior_t"):
        SPVDCompleter(tiny_ckpt, prior="superquadric", prior_t=1000)
    with pytest.raises(InputError, match="own prior"):
        SPVDCompleter(tiny_ckpt, prior="spvd")


def test_a_prior_seeds_the_diffusion_and_stays_close_at_a_low_step(tiny_ckpt):
    from tactilekit.geometry.metrics import chamfer_distance

    cloud = sphere_patch_cloud()
    sq = create("completer", "superquadric").complete(cloud, 512, rng=np.random.default_rng(0))
    rng = np.random.default_rng
    plain = SPVDCompleter(tiny_ckpt, prior="none").complete(cloud, 512, rng=rng(0))
    seeded = SPVDCompleter(tiny_ckpt, prior="superquadric", prior_t=5)
    belief = seeded.complete(cloud, 512, n_samples=2, rng=rng(0))
    assert belief.info["prior"] == "superquadric" and belief.samples.shape == (2, 512, 3)
    # Random weights: from noise the output is nowhere near the shape, from the prior
    # at step 5 it is the prior give or take the noise of that step.
    size = np.ptp(sq.points, axis=0).max()
    assert chamfer_distance(belief.points, sq.points) < 0.1 * size
    assert chamfer_distance(plain.points, sq.points) > 0.2 * size


class SlowPrior(Completer):
    """A prior that takes a known time: a ball after ``delay`` seconds."""

    name = "slow"

    def __init__(self, delay):
        self.delay = delay

    def _predict(self, cloud, n_points, n_samples, rng):
        time.sleep(self.delay)
        u = rng.normal(size=(n_samples, n_points, 3))
        u /= np.linalg.norm(u, axis=2, keepdims=True)
        samples = cloud.points.mean(axis=0) + 0.03 * u
        return Belief(samples[0], u[0], samples if n_samples > 1 else None)


def test_timings_add_up_with_a_slow_prior(tiny_ckpt):
    completer = SPVDCompleter(tiny_ckpt, prior="none", device="cpu")
    delay = 0.5
    completer.prior, completer.prior_name = SlowPrior(delay), "slow"
    info = completer.complete(sphere_patch_cloud(), 256, rng=np.random.default_rng(0)).info
    assert info["prior"] == "slow" and delay <= info["prior_time_s"] < delay + 0.5
    # The prior's time is counted once: the prior and the denoising loop make up the
    # call but for the checks and the normals (not time_s - 2 * prior_time_s).
    rest = info["time_s"] - info["prior_time_s"] - info["sampling_time_s"]
    assert info["sampling_time_s"] > 0 and 0 <= rest < 0.3 * delay
    assert info["time_per_step_s"] == pytest.approx(info["sampling_time_s"] / info["steps"])


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(3)
    model = SPVDUNet(TINY)
    path = save_checkpoint(
        tmp_path / "m.safetensors", model, lam=1.5, step=42, sampler={"steps": 3}
    )
    ck = load_checkpoint(path)
    assert ck.step == 42 and ck.lam == 1.5 and ck.config == TINY and ck.sampler == {"steps": 3}
    for k, v in model.state_dict().items():
        assert torch.equal(ck.model.state_dict()[k], v)
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file was moved into place
    raw = path.read_bytes()
    assert b"pickle" not in raw[:200] and raw[8:9] == b"{"  # safetensors header, no pickle


def _rewrite_meta(src, dst, **changes):
    from safetensors import safe_open
    from safetensors.torch import save_file

    with safe_open(str(src), "pt") as f:
        meta = dict(f.metadata())
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    meta.update(changes)
    save_file(tensors, str(dst), metadata=meta)
    return dst


def test_broken_checkpoints_are_checkpoint_errors(tmp_path, tiny_ckpt):
    raw = tiny_ckpt.read_bytes()
    (tmp_path / "trunc.safetensors").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 64 + b"not a checkpoint")
    (tmp_path / "empty.safetensors").write_bytes(b"")
    other = json.loads(TINY.to_json())
    other["widths"] = [8, 16, 32]
    bad_arch = dict(json.loads(TINY.to_json()), arch_version=99)
    cases = {
        "missing.safetensors": "no SPVD checkpoint",
        "trunc.safetensors": "not a readable",
        "junk.safetensors": "not a readable",
        "empty.safetensors": "not a readable",
        "version.safetensors": "schema version",
        "format.safetensors": "not a tactilekit SPVD",
        "arch.safetensors": "architecture",
        "widths.safetensors": "do not fit",
    }
    _rewrite_meta(tiny_ckpt, tmp_path / "version.safetensors", schema_version="99")
    _rewrite_meta(tiny_ckpt, tmp_path / "format.safetensors", format="something-else")
    _rewrite_meta(tiny_ckpt, tmp_path / "arch.safetensors", config=json.dumps(bad_arch))
    _rewrite_meta(tiny_ckpt, tmp_path / "widths.safetensors", config=json.dumps(other))
    for name, words in cases.items():
        with pytest.raises(CheckpointError, match=words) as info:
            SPVDCompleter(tmp_path / name)
        assert "\n" not in str(info.value), name


QUICK = dict(QUICK_RECIPE, log_every=20, val_samples=8)


def mid_t_loss(model, source, opts):
    """Noise-prediction MSE at t = 150, 300, 500 with fixed noise.

    The uniform-t loss is dominated by small t, where the tangential part of the noise
    on a surface cannot be predicted at all, and by large t, which the preconditioned
    head gets right from the start; the middle is where a model learns the shape.
    """
    rng = np.random.default_rng(99)
    exs = [make_example(source.cloud, source.points, rng, opts) for _ in range(8)]
    x0, cp, cn, cb = collate(exs, "cpu")
    sched, g, losses = Schedule(), torch.Generator().manual_seed(0), []
    with torch.no_grad():
        for t in (150, 300, 500):
            noise = torch.randn(x0.shape, generator=g)
            tt = torch.full((8,), t)
            pred = model.eval()(sched.q_sample(x0, tt, noise), tt, cp, cn, cb)
            losses.append(float(((pred - noise) ** 2).mean()))
    return float(np.mean(losses))


def test_tiny_model_learns_a_trivial_task(tmp_path):
    opts = TrainOptions(val_every=150, **QUICK)
    src = BallSource()
    torch.manual_seed(0)
    before = mid_t_loss(SPVDUNet(TINY), src, opts)  # train() initialises from the seed alike
    res = train(src, tmp_path, steps=150, batch_size=4, lr=3e-3, config=TINY, options=opts)
    after = mid_t_loss(load_checkpoint(res.model_path).model, src, opts)
    assert res.finished and after < 0.85 * before, (before, after)
    assert res.val_loss < res.history[0]["val_loss"]
    lines = [json.loads(s) for s in (tmp_path / "train.jsonl").read_text().splitlines()]
    assert {"step", "loss", "lr", "time"} <= set(lines[-1])
    # the result loads as a completer; its output is around the ball, in the world frame
    b = SPVDCompleter(res.model_path, steps=4).complete(
        src.cloud, n_points=128, rng=np.random.default_rng(0)
    )
    r = np.linalg.norm(b.points - [0.5, 0.0, 0.03], axis=1)
    assert np.isfinite(r).all() and np.median(r) < 0.3


def test_interrupted_training_resumes_to_the_same_weights(tmp_path):
    opts = TrainOptions(val_every=0, **dict(QUICK, save_every=3, log_every=1))
    kw = dict(steps=6, batch_size=2, lr=1e-3, config=TINY, options=opts, seed=3)
    straight = train(BallSource(), tmp_path / "a", **kw)

    stopped = train(
        BallSource(),
        tmp_path / "b",
        **dict(
            kw,
            options=TrainOptions(
                val_every=0, max_time=0.0, **dict(QUICK, save_every=3, log_every=1)
            ),
        ),
    )
    assert stopped.step == 0 and not stopped.finished

    def kill_at_5(info):  # dies after step 5, between the saves at 3 and 6
        if info.get("step") == 5:
            raise Killed

    with pytest.raises(Killed):
        train(BallSource(), tmp_path / "b", progress=kill_at_5, **kw)
    assert load_checkpoint(tmp_path / "b" / "last.safetensors").step == 3
    resumed = train(BallSource(), tmp_path / "b", **kw)
    assert resumed.step == 6 and resumed.finished
    assert resumed.history[0]["event"] == "resume" and resumed.history[0]["step"] == 3
    a = load_checkpoint(straight.model_path).model.state_dict()
    b = load_checkpoint(resumed.model_path).model.state_dict()
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-6), k
    again = train(BallSource(), tmp_path / "b", **kw)  # already done: nothing to do
    assert again.step == 6 and again.history == []
    with pytest.raises(CheckpointError, match="another architecture"):
        train(BallSource(), tmp_path / "b", **dict(kw, steps=8, config=SPVDConfig()))


def test_synthetic_source_gives_ordered_contacts_and_a_surface():
    src = SyntheticSource(n_gt=512)
    cloud, gt, gt_n = src.get(0, np.random.default_rng(0))
    assert len(cloud) >= 1 and gt.shape == (512, 3) and gt_n.shape == (512, 3)
    assert np.all(np.diff(cloud.interaction) >= 0)
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0)


def test_shipped_default_model_loads_and_completes():
    from tactilekit_plugins.completers.spvd.completer import DEFAULT_CHECKPOINT

    if not DEFAULT_CHECKPOINT.is_file():
        pytest.skip("no shipped weights in this checkout")
    from tactilekit.plugins import create
    from tactilekit.testing import check_completer

    completer = create("completer", "spvd")
    # The shipped sampler: the superquadric fit noised to t = 200, then the checkpoint's
    # 10 DDIM steps as 4 of DPM-Solver++(2M) on the quadratic grid.
    assert completer.train_step > 1000 and completer.steps == 4
    assert completer.solver == "dpm++2m" and completer.spacing == "quadratic"
    assert completer.prior_name == "superquadric" and completer.prior_t == 200
    check_completer(completer, n_points=256)


def test_spvd_noise_is_spvd_with_the_noise_start_weights():
    from tactilekit_plugins.completers.spvd.completer import NOISE_CHECKPOINT

    if not NOISE_CHECKPOINT.is_file():
        pytest.skip("no noise-start weights in this checkout")
    from tactilekit.plugins import create
    from tactilekit.testing import check_completer

    completer = create("completer", "spvd-noise")
    assert isinstance(completer, SPVDCompleter) and completer.name == "spvd-noise"
    assert completer.checkpoint_path == NOISE_CHECKPOINT
    # the paper's sampler, from pure noise, distilled into one network call, no guidance
    assert completer.prior_name is None and completer.steps == 1
    # and its teacher ships beside it (training continues from it, distillation starts)
    from tactilekit_plugins.completers.spvd.completer import NOISE_TEACHER_CHECKPOINT

    assert create("completer", "spvd-noise", checkpoint=NOISE_TEACHER_CHECKPOINT).steps == 6
    assert completer.solver == "dpm++2m" and completer.guidance == 1.0
    # and its wider pull onto the contacts (chosen on the validation splits)
    assert (completer.contact_sigma, completer.contact_iterations) == (0.5, 10)
    assert create("completer", "spvd").contact_iterations == 3
    # options as spvd's: another checkpoint, or the superquadric start
    seeded = create("completer", "spvd-noise", sampler="prior")
    assert seeded.prior_name == "superquadric"
    with pytest.raises(InputError, match="own prior"):
        create("completer", "spvd-noise", prior="spvd-noise")
    check_completer(completer, n_points=256)
    check_completer(completer, n_points=256)


def test_fine_tuning_starts_from_the_given_weights_and_keeps_to_t_max(tmp_path, tiny_ckpt):
    src = SyntheticSource()
    opts = TrainOptions(t_max=50, sampler_prior="gpis", **QUICK)
    start = load_checkpoint(tiny_ckpt).model.state_dict()
    res = train(src, tmp_path / "ft", steps=2, batch_size=2, options=opts, init=tiny_ckpt)
    ck = load_checkpoint(res.model_path)
    assert ck.config.to_json() == TINY.to_json() and ck.step == 2
    # Two small steps from the given weights stay near them (a fresh init would not).
    for k, v in ck.model.state_dict().items():
        assert torch.allclose(v, start[k], atol=0.05), k
    assert ck.sampler["prior"] == "gpis" and ck.sampler["prior_t"] == 50
    moved = [not torch.equal(v, start[k]) for k, v in ck.model.state_dict().items()]
    assert any(moved)
    with pytest.raises(CheckpointError):
        train(src, tmp_path / "bad", steps=1, options=opts, init=tmp_path / "missing.safetensors")
