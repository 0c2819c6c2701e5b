"""Tuning a few-step sampler on the true surfaces (``TrainOptions.tune_sampler``)."""

import warnings

import numpy as np
import pytest
import torch
from _spvd_quick import QUICK_RECIPE, TINY, BallSource
from tactilekit_plugins.completers.spvd import SPVDCompleter
from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint
from tactilekit_plugins.completers.spvd.diffusion import surface_loss, transport_cost
from tactilekit_plugins.completers.spvd.model import SPVDUNet
from tactilekit_plugins.completers.spvd.train import TrainOptions, train

from tactilekit.errors import InputError
from tactilekit.geometry.metrics import chamfer_distance

ONE_STEP = {"steps": 1, "solver": "dpm++2m", "spacing": "quadratic", "eta": 0.0, "clip_x0": 8.0}
QUICK = dict(QUICK_RECIPE, log_every=1, val_every=0)


def start_file(tmp_path, sampler=None):
    torch.manual_seed(0)
    return save_checkpoint(
        tmp_path / "start.safetensors", SPVDUNet(TINY), lam=1.0, sampler=sampler or ONE_STEP
    )


def test_the_loss_is_the_evaluations_chamfer_plus_the_contacts_distance():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 300, 3))
    x, y = torch.tensor(a[None], dtype=torch.float32), torch.tensor(b[None], dtype=torch.float32)
    assert float(surface_loss(x, y)) == pytest.approx(chamfer_distance(a, b), rel=1e-5)
    assert float(surface_loss(x, x)) == pytest.approx(0.0, abs=1e-3)
    # Contacts on the sample cost nothing; contacts 0.5 off every sampled point cost 0.5 w.
    on, batch = x[0, :20], torch.zeros(20, dtype=torch.long)
    assert float(surface_loss(x, x, on, batch, 2.0)) == pytest.approx(0.0, abs=1e-3)
    far = torch.full((1, 3), 100.0)
    off = torch.tensor([[100.5, 100.0, 100.0]])
    loss = surface_loss(far[None], far[None], off, torch.zeros(1, dtype=torch.long), 2.0)
    assert float(loss) == pytest.approx(1.0, abs=1e-3)
    # Weights weigh each sample's term in the mean.
    pair = torch.cat([x, x + 1.0]), torch.cat([x, x])
    w = torch.tensor([0.0, 2.0])
    assert float(surface_loss(*pair, weights=w)) == pytest.approx(
        float(surface_loss(pair[0][1:], pair[1][1:])), rel=1e-5
    )


def test_tuning_brings_the_one_step_sample_to_the_surface_and_keeps_its_sampler(tmp_path):
    path = start_file(tmp_path)
    source = BallSource(8)
    rng = np.random.default_rng(0)

    def chamfer(ck):
        comp = SPVDCompleter(ck, device="cpu")
        return np.mean(
            [
                chamfer_distance(comp.complete(c, 64, rng=np.random.default_rng(k)).points, g)
                for k, (c, g, _) in enumerate(source.get(i, rng) for i in range(4))
            ]
        )

    opts = TrainOptions(
        **dict(QUICK, val_every=40, val_samples=4, val_chamfer_samples=2),
        tune_sampler=True,
        ema_decay=0.0,
    )
    result = train(
        source, tmp_path / "tuned", steps=80, batch_size=4, lr=3e-3, options=opts, init=path
    )
    assert result.finished and result.val_chamfer_mm is not None
    assert (tmp_path / "tuned" / "best.safetensors").exists()
    assert chamfer(result.model_path) < 0.7 * chamfer(path)
    tuned = load_checkpoint(result.model_path)
    assert tuned.sampler == ONE_STEP
    comp = SPVDCompleter(result.model_path)
    assert (comp.steps, comp.solver, comp.prior_name) == (1, "dpm++2m", None)


def test_what_cannot_be_tuned_is_refused(tmp_path):
    with pytest.raises(InputError, match="give init"):
        train(
            BallSource(), tmp_path / "a", steps=1, options=TrainOptions(**QUICK, tune_sampler=True)
        )
    prior = start_file(tmp_path, dict(ONE_STEP, prior="superquadric", prior_t=200))
    with pytest.raises(InputError, match="prior"):
        opts = TrainOptions(**QUICK, tune_sampler=True)
        train(BallSource(), tmp_path / "b", steps=1, options=opts, init=prior)
    path = start_file(tmp_path)
    with pytest.raises(InputError, match="choose one"):
        opts = TrainOptions(**QUICK, tune_sampler=True, distill=str(path))
        train(BallSource(), tmp_path / "c", steps=1, options=opts, init=path)


def test_the_density_term_costs_points_piled_on_one_patch_that_the_plain_chamfer_rewards():
    torch.manual_seed(0)
    truth = torch.nn.functional.normalize(torch.randn(1, 500, 3), dim=2)
    spread = torch.nn.functional.normalize(torch.randn(1, 500, 3), dim=2)
    piled = spread.clone()  # half the points on five true points, as on a measured patch
    piled[0, :250] = truth[0, :5].repeat(50, 1) + 0.001 * torch.randn(250, 3)
    assert float(surface_loss(piled, truth)) < float(surface_loss(spread, truth))

    def density(x):
        return float(surface_loss(x, truth, density_weight=1.0) - surface_loss(x, truth))

    assert density(piled) > density(spread) + 0.03
    assert density(truth) == pytest.approx(0.0, abs=5e-3)  # each point its own neighbour


def test_the_transport_term_matches_one_to_one_so_a_pile_cannot_pay():
    torch.manual_seed(0)
    truth = torch.nn.functional.normalize(torch.randn(1, 500, 3), dim=2)
    spread = torch.nn.functional.normalize(torch.randn(1, 500, 3), dim=2)
    piled = spread.clone()
    piled[0, :250] = truth[0, :5].repeat(50, 1) + 0.001 * torch.randn(250, 3)
    gen = torch.Generator().manual_seed(0)
    # All points matched: a set costs nothing against itself, a small shift its length.
    assert float(transport_cost(truth, truth, 500, generator=gen)) == pytest.approx(0, abs=0.01)
    shift = torch.tensor([0.05, 0.0, 0.0])
    assert float(transport_cost(truth + shift, truth, 500, generator=gen)) == pytest.approx(
        0.05, abs=0.01
    )

    def transport(x):
        return float(surface_loss(x, truth, transport_weight=1.0, generator=gen)) - float(
            surface_loss(x, truth)
        )

    assert transport(piled) > transport(spread) + 0.2
    # Its gradient moves the piled points, not only its value.
    x = piled.clone().requires_grad_()
    surface_loss(x, truth, transport_weight=1.0, generator=gen).backward()
    assert float(x.grad[0, :250].norm(dim=1).mean()) > 0


def test_a_relative_contact_term_asks_no_more_density_on_the_contacts_than_the_truths():
    torch.manual_seed(0)
    truth = torch.nn.functional.normalize(torch.randn(1, 500, 3), dim=2)
    contacts = torch.nn.functional.normalize(torch.randn(40, 3), dim=1)  # between true points
    batch = torch.zeros(40, dtype=torch.long)

    def contact_term(x, relative):
        both = surface_loss(x, truth, contacts, batch, 1.0, contact_relative=relative)
        return float(both - surface_loss(x, truth))

    # The true surface's own points are some way from each contact; the plain term asks
    # a sample to beat that (by piling), the relative one does not.
    assert contact_term(truth, relative=False) > 0.02
    assert contact_term(truth, relative=True) == pytest.approx(0.0, abs=1e-6)
    off = truth * 1.1  # a sample 10 % outside the surface still pays
    assert contact_term(off, relative=True) > 0.05


def test_a_tune_with_the_transport_term_runs_and_records_its_loss(tmp_path):
    import json

    path = start_file(tmp_path)
    opts = TrainOptions(
        **QUICK, tune_sampler=True, transport_weight=1.0, contact_relative=True, ema_decay=0.0
    )
    result = train(BallSource(4), tmp_path / "t", steps=4, batch_size=2, options=opts, init=path)
    assert result.finished
    extra = json.loads(load_checkpoint(result.model_path).metadata["extra"])
    assert extra["options"]["transport_weight"] == 1.0 and extra["options"]["contact_relative"]
    with pytest.raises(InputError, match="transport_weight"):
        bad = TrainOptions(**QUICK, tune_sampler=True, transport_weight=-1.0)
        train(BallSource(), tmp_path / "u", steps=1, options=bad, init=path)


def test_the_library_warns_that_a_tune_only_loss_option_is_ignored_without_the_tune(tmp_path):
    # The CLI refuses these; train() keeps running (its callers were promised that) but
    # says the option is not trained and that it will become an error.
    opts = TrainOptions(**QUICK, transport_weight=1.0, contact_relative=True)
    with pytest.warns(FutureWarning, match="contact_relative, transport_weight .*ignored"):
        result = train(BallSource(2), tmp_path / "w", steps=1, batch_size=2, options=opts)
    assert result.finished
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)  # the defaults say nothing
        train(BallSource(2), tmp_path / "q", steps=1, batch_size=2, options=TrainOptions(**QUICK))
