import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.explore.candidates import (
    CandidateConfig,
    information_gain,
    palm_poses,
    sample_candidates,
)
from tactilekit.types import Belief


def sphere(n, r=0.03, rng=None):
    rng = rng or np.random.default_rng(0)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return r * u, u


def test_information_gain_is_the_self_information():
    d = np.array([0.0, 0.01, 0.02])
    np.testing.assert_allclose(information_gain(d, 0.01), -np.log(np.exp(-(d**2) / 2e-4)))


def test_palm_poses_face_the_surface():
    rng = np.random.default_rng(1)
    pts, nrm = sphere(50, rng=rng)
    T = palm_poses(pts, nrm, rng.uniform(-np.pi, np.pi, 50), standoff=0.05)
    R = T[:, :3, :3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (50, 1, 1)), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(T[:, :3, 2], -nrm, atol=1e-9)  # palm normal into the object
    np.testing.assert_allclose(np.linalg.norm(T[:, :3, 3] - pts, axis=1), 0.05)
    # Travelling along the palm normal from the start pose reaches the target.
    np.testing.assert_allclose(T[:, :3, 3] + 0.05 * T[:, :3, 2], pts, atol=1e-12)


def test_candidates_avoid_what_is_measured():
    pts, nrm = sphere(2000)
    measured = pts[pts[:, 0] > 0.01]  # the +x cap has been touched
    cand = sample_candidates(Belief(pts, nrm), measured, np.random.default_rng(0))
    assert len(cand) == 500
    assert (cand.d_min > 0.005).all()
    assert (cand.targets[:, 0] < 0.01).all()
    # Importance sampling favours the far side (largest d_min) over the rim.
    assert np.mean(cand.targets[:, 0] < -0.015) > 0.5


def test_fully_covered_belief_gives_no_candidates():
    pts, nrm = sphere(500)
    cand = sample_candidates(Belief(pts, nrm), pts, np.random.default_rng(0))
    assert len(cand) == 0


def test_footprint_sums_gain_and_normals_are_estimated_when_missing():
    pts, _ = sphere(1500)
    measured = pts[pts[:, 0] > 0.0]
    cfg = CandidateConfig(k=50, footprint=0.01)
    cand = sample_candidates(Belief(pts), measured, np.random.default_rng(0), cfg)
    single = sample_candidates(
        Belief(pts), measured, np.random.default_rng(0), CandidateConfig(k=50)
    )
    assert cand.ig.mean() > 3 * single.ig.mean()
    # Estimated normals still point the palm into the sphere.
    inward = np.sum(cand.poses[:, :3, 2] * cand.targets, axis=1)
    assert (inward < 0).all()


def test_no_measurement():
    pts, nrm = sphere(100)
    with pytest.raises(InputError):
        sample_candidates(Belief(pts, nrm), np.zeros((0, 3)), np.random.default_rng(0))
