"""Distilling the noise-start sampler into fewer steps (``TrainOptions.distill``)."""

import numpy as np
import pytest
import torch
from _spvd_quick import QUICK_RECIPE, TINY, BallSource
from tactilekit_plugins.completers.spvd import SPVDCompleter
from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint
from tactilekit_plugins.completers.spvd.diffusion import Schedule, distillation_loss
from tactilekit_plugins.completers.spvd.model import SPVDUNet
from tactilekit_plugins.completers.spvd.train import (
    TrainOptions,
    collate,
    make_example,
    train,
)

from tactilekit.errors import InputError

TEACHER_SAMPLER = {"steps": 6, "solver": "dpm++2m", "spacing": "quadratic", "eta": 0.0}
QUICK = dict(QUICK_RECIPE, log_every=1, val_every=0)


def teacher_file(tmp_path, sampler=None):
    torch.manual_seed(0)
    net = SPVDUNet(TINY)
    return save_checkpoint(
        tmp_path / "teacher.safetensors", net, lam=1.0, sampler=sampler or TEACHER_SAMPLER
    )


def batch():
    src, rng = BallSource(4), np.random.default_rng(0)
    opts = TrainOptions(**QUICK)
    exs = [make_example(*src.get(i, rng)[:2], rng, opts) for i in range(4)]
    return collate(exs, "cpu")


def loss_of(student, teacher, student_steps, seed=3):
    x0, cp, cn, cb = batch()
    return distillation_loss(
        lambda x, t: student(x, t, cp, cn, cb),
        lambda x, t: teacher(x, t, cp, cn, cb),
        Schedule(TINY.T, TINY.beta_start, TINY.beta_end),
        tuple(x0.shape),
        steps=student_steps,
        teacher_steps=6,
        generator=torch.Generator().manual_seed(seed),
        clip_x0=8.0,
    )


def test_the_loss_is_the_gap_between_the_two_trajectories_and_trains_only_the_student():
    torch.manual_seed(0)
    teacher, student = SPVDUNet(TINY).eval(), SPVDUNet(TINY)
    student.load_state_dict(teacher.state_dict())
    # The same network with the teacher's own steps lands on the teacher's sample.
    assert float(loss_of(student, teacher, 6).detach()) == pytest.approx(0.0, abs=1e-10)
    loss = loss_of(student, teacher, 2)
    assert float(loss.detach()) > 1e-4
    loss.backward()
    grads = [p.grad for p in student.parameters() if p.grad is not None]
    assert grads and any(float(g.abs().max()) > 0 for g in grads)
    assert all(p.grad is None for p in teacher.parameters())


def test_distilling_brings_the_few_step_sample_to_the_teacher_and_ships_its_sampler(tmp_path):
    path = teacher_file(tmp_path)
    teacher = load_checkpoint(path).model
    opts = TrainOptions(**QUICK, distill=str(path), distill_steps=2)
    result = train(
        BallSource(8), tmp_path / "student", steps=40, batch_size=4, lr=3e-3, options=opts
    )
    assert result.finished
    student = load_checkpoint(result.model_path)
    with torch.no_grad():
        before = float(loss_of(teacher, teacher, 2))
        after = float(loss_of(student.model, teacher, 2))
    assert after < 0.7 * before
    s = student.sampler
    assert (s["steps"], s["teacher_steps"], s["solver"], s["spacing"]) == (
        2,
        6,
        "dpm++2m",
        "quadratic",
    )
    assert s["distilled_from"] == str(path)
    completer = SPVDCompleter(result.model_path)
    assert (completer.steps, completer.solver, completer.prior_name) == (2, "dpm++2m", None)
    belief = completer.complete(BallSource().cloud, 64, rng=np.random.default_rng(0))
    assert belief.points.shape == (64, 3) and np.isfinite(belief.points).all()


def test_what_cannot_be_distilled_is_refused(tmp_path):
    prior = teacher_file(tmp_path, dict(TEACHER_SAMPLER, prior="superquadric", prior_t=200))
    with pytest.raises(InputError, match="prior"):
        train(
            BallSource(), tmp_path / "a", steps=1, options=TrainOptions(**QUICK, distill=str(prior))
        )
    path = teacher_file(tmp_path)
    with pytest.raises(InputError, match="fewer than the teacher's 6"):
        opts = TrainOptions(**QUICK, distill=str(path), distill_steps=6)
        train(BallSource(), tmp_path / "b", steps=1, options=opts)
