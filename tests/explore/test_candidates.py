import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.explore.candidates import (
    CandidateConfig,
    information_gain,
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


def test_candidate_poses_face_their_targets_with_uniform_yaw():
    pts, nrm = sphere(2000)
    belief = Belief(pts, nrm)
    cand = sample_candidates(belief, pts[pts[:, 0] > 0.01], np.random.default_rng(1))
    T = cand.poses
    R = T[:, :3, :3]
    n = cand.targets / 0.03  # the sphere's outward normals
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (len(T), 1, 1)), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(T[:, :3, 2], -n, atol=1e-9)  # palm normal into the object
    # Travelling the standoff along the palm normal from the start pose reaches the target.
    np.testing.assert_allclose(T[:, :3, 3] + 0.05 * T[:, :3, 2], cand.targets, atol=1e-12)
    # The yaw is uniform: measured from facing_frame's reference, no quarter is favoured.
    from tactilekit.transforms import facing_frame

    ref = facing_frame(cand.targets, n)  # yaw 0
    yaw = np.arctan2(np.sum(T[:, :3, 0] * ref[:, :3, 1], 1), np.sum(T[:, :3, 0] * ref[:, :3, 0], 1))
    counts = np.histogram(yaw, bins=4, range=(-np.pi, np.pi))[0]
    assert counts.min() > 0.15 * len(T)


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


def test_the_old_palm_poses_still_answer_for_one_version():
    from tactilekit.explore.candidates import palm_poses

    pts, nrm = sphere(20)
    yaw = np.linspace(-3, 3, 20)
    with pytest.deprecated_call():
        T = palm_poses(pts, nrm, yaw, 0.05)
    # the old convention: yaw 0 put palm x along reference x normal
    ref = np.where(np.abs(nrm[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    x0 = np.cross(ref, -nrm)
    x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
    y0 = np.cross(-nrm, x0)
    x = np.cos(yaw)[:, None] * x0 + np.sin(yaw)[:, None] * y0
    np.testing.assert_allclose(T[:, :3, 0], x, atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 3], pts + 0.05 * nrm, atol=1e-12)
