"""spvd sampling: the DPM-Solver++ solver, the contacts' pull, the sampler options, the CLI."""

import json

import numpy as np
import pytest
import torch
from _spvd_quick import TINY
from tactilekit_plugins.completers.spvd import SPVDCompleter
from tactilekit_plugins.completers.spvd.checkpoint import save_checkpoint
from tactilekit_plugins.completers.spvd.completer import DEFAULT_CHECKPOINT
from tactilekit_plugins.completers.spvd.contacts import (
    contact_distances,
    pull_to_contacts,
    smallest_axes,
)
from tactilekit_plugins.completers.spvd.diffusion import Schedule, ddim_sample
from tactilekit_plugins.completers.spvd.model import SPVDUNet
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.cloud_io import read_cloud, write_cloud
from tactilekit.errors import InputError
from tactilekit.testing import sphere_patch_cloud


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    """A random-weight tiny model, sampling with 3 steps."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("spvd") / "tiny.safetensors"
    save_checkpoint(path, SPVDUNet(TINY), lam=1.0, step=0, sampler={"steps": 3, "clip_x0": 8.0})
    return path


def gaussian_oracle(sched, s, seen):
    """The exact epsilon of data ~ N(0, s^2): E[eps | x_t] = sqrt(1 - ab) x / (ab s^2 + 1 - ab)."""
    ab = sched.alphas_cumprod.float()

    def eps(x, t):
        if not seen:
            seen.append(x.clone())
        a = ab[t][:, None, None]
        return (1 - a).sqrt() * x / (a * s * s + 1 - a)

    return eps


def ode_error(solver, steps, s=0.5):
    """Relative max error of the sample against the probability-flow ODE's exact end.

    For Gaussian data the ODE scales x_T by s / sqrt(ab_T s^2 + 1 - ab_T).
    """
    sched = Schedule()
    seen = []
    g = torch.Generator().manual_seed(0)
    out = ddim_sample(
        gaussian_oracle(sched, s, seen), sched, (1, 256, 3), steps, generator=g, solver=solver
    )
    ab_t = sched.alphas_cumprod[999].float()
    exact = seen[0] * s / (ab_t * s * s + 1 - ab_t).sqrt()
    return float((out - exact).abs().max() / exact.abs().max())


def test_dpm_solver_follows_the_ode_closer_than_ddim():
    for steps in (10, 20):
        assert ode_error("dpm++2m", steps) < 0.8 * ode_error("ddim", steps)
    # Both converge with more steps; the second-order one faster.
    assert ode_error("dpm++2m", 40) < 0.5 * ode_error("dpm++2m", 10)


def test_solvers_recover_a_point_mass_and_refuse_bad_settings():
    sched = Schedule()
    target = torch.tensor([0.5, -1.0, 2.0])
    ab = sched.alphas_cumprod.float()

    def oracle(x, t):
        a = ab[t][:, None, None]
        return (x - a.sqrt() * target) / (1 - a).sqrt()

    for steps in (1, 2, 5):
        out = ddim_sample(oracle, sched, (2, 32, 3), steps=steps, solver="dpm++2m")
        assert torch.allclose(out, target.expand(2, 32, 3), atol=1e-3)
    with pytest.raises(ValueError, match="eta must be 0"):
        ddim_sample(oracle, sched, (1, 8, 3), steps=3, eta=0.5, solver="dpm++2m")
    with pytest.raises(ValueError, match="unknown solver"):
        ddim_sample(oracle, sched, (1, 8, 3), steps=3, solver="euler")


def test_x0_correction_is_applied_and_the_next_steps_follow_it():
    sched = Schedule()
    seen = []

    def zero(x, t):
        return torch.zeros_like(x)

    def to_origin(x0, t):
        seen.append(t)
        return torch.zeros_like(x0)

    for solver in ("ddim", "dpm++2m"):
        seen.clear()
        out = ddim_sample(zero, sched, (1, 16, 3), steps=4, solver=solver, x0_fn=to_origin)
        assert seen == [999, 666, 333, 0] and float(out.abs().max()) == 0.0
    seen.clear()
    ddim_sample(zero, sched, (1, 16, 3), steps=4, x0_fn=to_origin, spacing="quadratic")
    assert seen == [999, 562, 250, 62]  # trailing: no call at t = 0


def sphere(n, radius, rng):
    u = rng.normal(size=(n, 3))
    return radius * u / np.linalg.norm(u, axis=1, keepdims=True)


def test_pull_makes_the_surface_pass_through_the_contacts_and_leaves_the_far_side():
    rng = np.random.default_rng(0)
    points = sphere(2048, 1.1, rng)  # the generated surface: 10 % too large
    contacts = sphere(3000, 1.0, rng)
    contacts = contacts[contacts[:, 2] > 0.6]  # measured on one cap only
    before = contact_distances(contacts, points)["plane"].mean()
    moved = pull_to_contacts(points, contacts, sigma=0.2)
    after = contact_distances(contacts, moved)
    assert before > 0.09 and after["plane"].mean() < 0.01
    # The nearest-point distance is the points' spacing, not the surface's offset.
    assert after["point"].mean() > 3 * after["plane"].mean()
    far = points[:, 2] < -0.2
    assert np.abs(moved[far] - points[far]).max() < 1e-3
    # The points moved along the normal (radially here), not onto the contacts.
    r0, r1 = np.linalg.norm(points, axis=1), np.linalg.norm(moved, axis=1)
    assert np.allclose(moved / r1[:, None], points / r0[:, None], atol=0.02)
    assert not (np.abs(moved[:, None] - contacts[None]).sum(-1) < 1e-9).any()


def test_pull_with_measured_normals_flattens_a_noisy_layer_onto_the_contacts():
    rng = np.random.default_rng(2)
    noisy = sphere(2048, 1.1, rng) * rng.uniform(0.97, 1.03, (2048, 1))  # a thick layer
    contacts = sphere(3000, 1.0, rng)
    contacts = contacts[contacts[:, 2] > 0.6]
    normals = contacts / np.linalg.norm(contacts, axis=1, keepdims=True)
    plain = pull_to_contacts(noisy, contacts, sigma=0.2)
    projected = pull_to_contacts(noisy, contacts, sigma=0.2, normals=normals)
    near = noisy[:, 2] > 0.75  # among the contacts: radius 1 exactly, up to the layer
    spread = [np.linalg.norm(p[near], axis=1).std() for p in (noisy, plain, projected)]
    assert spread[2] < 0.5 * spread[0] and spread[2] < 0.8 * spread[1], spread
    # On the contacts' surface within its curvature over sigma (tangent planes lie outside).
    assert abs(np.linalg.norm(projected[near], axis=1).mean() - 1.0) < 0.01


def test_plane_normals_are_the_smallest_principal_axes_even_when_degenerate():
    rng = np.random.default_rng(0)
    flat = rng.normal(size=(500, 10, 3)) * np.array([1.0, 0.4, 1e-3])  # noisy planes
    rot = np.linalg.qr(rng.normal(size=(500, 3, 3)))[0]
    nb = np.einsum("mij,mkj->mki", rot, flat)
    d = nb - nb.mean(axis=1, keepdims=True)
    cov = d.transpose(0, 2, 1) @ d
    # A line, a point, an isotropic ball, a diagonal matrix: no unique or no cross-product
    # answer, where the closed form must still give a unit axis of the smallest eigenvalue.
    cov[:4] = [np.outer([1, 2, 3], [1, 2, 3]), np.zeros((3, 3)), np.eye(3), np.diag([3, 1, 2])]
    axes = smallest_axes(cov)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-12)
    rayleigh = np.einsum("mi,mij,mj->m", axes, cov, axes)
    np.testing.assert_allclose(rayleigh, np.linalg.eigvalsh(cov)[:, 0], atol=1e-12)
    np.testing.assert_allclose(np.abs(axes[3]), [0, 1, 0], atol=1e-12)
    truth = rot[4:, :, 2]  # the rotated third axis: the planes' normal
    assert np.abs(np.einsum("mi,mi->m", axes[4:], truth)).min() > 0.999


def test_pull_without_contacts_or_points_changes_nothing():
    pts = sphere(64, 1.0, np.random.default_rng(1))
    assert np.array_equal(pull_to_contacts(pts, np.zeros((0, 3)), 0.2), pts)


def test_completer_pull_brings_the_belief_to_the_contacts(tiny_ckpt):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=300, cap=1.0)
    rng = np.random.default_rng
    off = SPVDCompleter(tiny_ckpt, contact_sigma=0.0, prior="superquadric", prior_t=5)
    on = SPVDCompleter(tiny_ckpt, prior="superquadric", prior_t=5)  # default: pulled
    b0, b1 = off.complete(cloud, 512, rng=rng(0)), on.complete(cloud, 512, rng=rng(0))
    d0 = contact_distances(cloud.points, b0.points)["plane"].mean()
    d1 = contact_distances(cloud.points, b1.points)["plane"].mean()
    assert b1.info["contact_sigma"] == 0.2 and b0.info["contact_sigma"] == 0.0
    assert d1 < 0.5 * d0
    assert not np.isin(b1.points.view("f8,f8,f8"), cloud.points.view("f8,f8,f8")).any()
    # The in-loop correction of the late steps (and the final pull) from further up.
    kw = dict(prior="superquadric", prior_t=80)
    b3 = SPVDCompleter(tiny_ckpt, contact_sigma=0.0, **kw).complete(cloud, 512, rng=rng(0))
    b2 = SPVDCompleter(tiny_ckpt, contact_t=60, **kw).complete(cloud, 512, rng=rng(0))
    d3 = contact_distances(cloud.points, b3.points)["plane"].mean()
    assert b2.info["contact_t"] == 60
    assert contact_distances(cloud.points, b2.points)["plane"].mean() < 0.5 * d3


def test_the_pull_on_a_dense_cloud_uses_a_subset_and_still_reaches_every_part(tiny_ckpt):
    from tactilekit_plugins.completers.spvd.completer import MAX_PULL_CONTACTS

    cloud = sphere_patch_cloud(np.random.default_rng(1), n=MAX_PULL_CONTACTS + 1500, cap=1.0)
    rng = np.random.default_rng
    kw = dict(prior="superquadric", prior_t=5)
    b0 = SPVDCompleter(tiny_ckpt, contact_sigma=0.0, **kw).complete(cloud, 512, rng=rng(0))
    b1 = SPVDCompleter(tiny_ckpt, **kw).complete(cloud, 512, rng=rng(0))
    d0 = contact_distances(cloud.points, b0.points)["plane"]
    d1 = contact_distances(cloud.points, b1.points)["plane"]
    # Every contact, in the subset or not, ends up nearer the belief.
    assert d1.mean() < 0.5 * d0.mean() and np.percentile(d1, 95) < np.percentile(d0, 95)


def test_sampler_options_reach_the_sampler(tiny_ckpt):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=200, cap=1.0)
    rng = np.random.default_rng
    noise = SPVDCompleter(tiny_ckpt, sampler="noise", steps=2, solver="ddim")
    assert noise.prior is None and noise.steps == 2 and noise.solver == "ddim"
    prior = SPVDCompleter(tiny_ckpt, sampler="prior")  # the checkpoint names none
    assert prior.prior_name == "superquadric"
    # The default solver takes 0.4 of the checkpoint's (DDIM) steps, rounded up.
    default = SPVDCompleter(tiny_ckpt)
    assert (default.solver, default.spacing, default.steps) == ("dpm++2m", "quadratic", 2)
    ddim = SPVDCompleter(tiny_ckpt, eta=1.0)  # eta > 0 is DDIM's
    assert (ddim.solver, ddim.spacing, ddim.steps) == ("ddim", "linear", 3)
    a = SPVDCompleter(tiny_ckpt, steps=2).complete(cloud, 128, rng=rng(0))
    guided = SPVDCompleter(tiny_ckpt, steps=2, guidance=3.0)
    b = guided.complete(cloud, 128, rng=rng(0))
    assert b.info["guidance"] == 3.0 and not np.allclose(a.points, b.points)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(solver="euler"), "unknown solver"),
        (dict(spacing="cosine"), "unknown step spacing"),
        (dict(steps=0), "steps must be"),
        (dict(solver="dpm++2m", eta=0.5), "deterministic"),
        (dict(guidance=-1.0), "guidance"),
        (dict(guidance=11.0), "guidance"),
        (dict(guidance="2"), "guidance"),
        (dict(sampler="ddpm"), "unknown sampler"),
        (dict(sampler="noise", prior="superquadric"), "starts from noise"),
        (dict(sampler="prior", prior="none"), "needs a prior"),
        (dict(contact_sigma=-0.1), "contact_sigma"),
        (dict(contact_t=1000), "contact_t"),
        (dict(contact_iterations=0), "contact_iterations"),
        (dict(contact_iterations=1.5), "contact_iterations"),
        (dict(pool=0), "pool must be"),
        (dict(pool=17), "pool must be"),
        (dict(pool=2.0), "pool must be"),
    ],
)
def test_bad_sampler_options_are_input_errors(tiny_ckpt, kwargs, match):
    with pytest.raises(InputError, match=match):
        SPVDCompleter(tiny_ckpt, **kwargs)


def test_the_pull_defaults_to_the_checkpoints_and_the_caller_overrides(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "pull.safetensors"
    sampler = {"steps": 2, "contact_sigma": 0.5, "contact_iterations": 7}
    save_checkpoint(path, SPVDUNet(TINY), lam=1.0, step=0, sampler=sampler)
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=200, cap=1.0)
    info = SPVDCompleter(path).complete(cloud, 128, rng=np.random.default_rng(0)).info
    assert (info["contact_sigma"], info["contact_iterations"]) == (0.5, 7)
    mine = SPVDCompleter(path, contact_sigma=0.2, contact_iterations=3)
    assert (mine.contact_sigma, mine.contact_iterations) == (0.2, 3)
    plain = SPVDCompleter(path, contact_sigma=0.0)  # 0 still turns it off
    a = plain.complete(cloud, 128, rng=np.random.default_rng(0)).points
    b = SPVDCompleter(path).complete(cloud, 128, rng=np.random.default_rng(0)).points
    assert not np.allclose(a, b)


def test_pool_draws_each_sample_from_the_union_of_several(tiny_ckpt):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=200, cap=1.0)
    rng = np.random.default_rng
    plain = SPVDCompleter(tiny_ckpt, steps=2).complete(cloud, 128, n_samples=6, rng=rng(0))
    pooled = SPVDCompleter(tiny_ckpt, steps=2, pool=3).complete(cloud, 128, n_samples=2, rng=rng(0))
    assert pooled.samples.shape == (2, 128, 3) and pooled.info["pool"] == 3
    np.testing.assert_array_equal(pooled.points, pooled.samples[0])
    rows = plain.samples.view("f8,f8,f8")[..., 0]  # (6, 128): a point as one value
    for k in range(2):
        got = pooled.samples[k].view("f8,f8,f8")[:, 0]
        source = [np.isin(got, rows[j]).sum() for j in range(6)]
        # Every point comes from its own group of three samples, and each of the three
        # gives some (about a third).
        assert sum(source[3 * k : 3 * k + 3]) == 128 and min(source[3 * k : 3 * k + 3]) > 20
    with pytest.raises(InputError, match="at most 64"):
        SPVDCompleter(tiny_ckpt, steps=1, pool=16).complete(cloud, 16, n_samples=5)


def run(*args):
    return CliRunner().invoke(build_app(), [str(a) for a in args])


@pytest.fixture
def cloud_file(tmp_path):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=300, cap=1.0)
    write_cloud(tmp_path / "in.ply", cloud.points, cloud.normals)
    return tmp_path / "in.ply"


def test_cli_exposes_the_sampler_and_writes_normals(cloud_file, tmp_path):
    if not DEFAULT_CHECKPOINT.is_file():
        pytest.skip("no shipped weights in this checkout")
    out = tmp_path / "out.ply"
    args = ["complete", cloud_file, "-o", out, "--points", 128, "--json"]
    res = run(*args, "--sampler", "noise", "--steps", 2, "--solver", "ddim")
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["prior"] is None and data["steps"] == 2 and data["solver"] == "ddim"
    pred = read_cloud(out)
    assert len(pred) == 128 and np.allclose(np.linalg.norm(pred.normals, axis=1), 1.0)
    res = run(*args, "--sampler", "prior", "--steps", 1, "--contact-sigma", 0)
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["prior"] == "superquadric" and data["contact_sigma"] == 0.0


def test_cli_takes_the_sampler_options_for_spvd_noise_too(cloud_file, tmp_path):
    from tactilekit_plugins.completers.spvd.completer import NOISE_CHECKPOINT

    if not NOISE_CHECKPOINT.is_file():
        pytest.skip("no noise-start weights in this checkout")
    out = tmp_path / "out.ply"
    args = ["complete", cloud_file, "-o", out, "--points", 128, "--json", "-c", "spvd-noise"]
    res = run(*args, "--steps", 2)
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["completer"] == "spvd-noise" and data["prior"] is None and data["steps"] == 2
    res = run(*args, "--steps", 1, "--pool", 2, "--samples", 2)
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["pool"] == 2
    assert np.load(out.with_suffix(".samples.npz"))["samples"].shape == (2, 128, 3)


def test_cli_baseline_output_has_normals_too(cloud_file, tmp_path):
    res = run("complete", cloud_file, "-o", tmp_path / "o.npz", "-c", "gpis", "--points", 64)
    assert res.exit_code == 0, res.stderr
    pred = read_cloud(tmp_path / "o.npz")
    assert np.allclose(np.linalg.norm(pred.normals, axis=1), 1.0)


@pytest.mark.parametrize(
    "args, match",
    [
        (["--sampler", "ddpm"], "--sampler ddpm"),
        (["--solver", "euler"], "--solver euler"),
        (["--steps", 0], "--steps"),
        (["--guidance", 11], "--guidance"),
        (["--contact-sigma", -1], "--contact-sigma"),
        (["-c", "gpis", "--steps", 4], "sampler options of the spvd completer"),
        (["-c", "gpis", "--pool", 2], "--pool: sampler options of the spvd completer"),
        (["--pool", 17], "--pool"),
        (["--pool", 8, "--samples", 9], "at most 64"),
    ],
)
def test_cli_bad_sampler_options_are_one_line_usage_errors(cloud_file, args, match, capsys):
    from tactilekit.cli import main

    assert main(["complete", str(cloud_file), *map(str, args)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err and match in err
