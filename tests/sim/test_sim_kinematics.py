from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from tactilekit.errors import InputError
from tactilekit.kinematics import (
    UR5E_HOME,
    ArmKinematics,
    pose_error,
    rotation_log,
    ur5e_kinematics,
    ur5e_urdf_bytes,
)
from tactilekit.sim.arm import ArmBody


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics()


def test_urdf_fix_strips_drake_attributes():
    data = ur5e_urdf_bytes()
    assert isinstance(data, bytes)
    assert b"drake:" not in data
    assert b"shoulder_pan_joint" in data


def test_fk_matches_pybullet_tool0(kin):
    client = p.connect(p.DIRECT)
    try:
        arm = ArmBody(client)
        rng = np.random.default_rng(0)
        Q = rng.uniform(-3.0, 3.0, (25, 6))
        T = kin.fk(Q)
        assert T.shape == (25, 4, 4) and T.dtype == np.float64
        for q, Tk in zip(Q, T, strict=True):
            arm.set_q(q)
            np.testing.assert_allclose(arm.tool0_pose(), Tk, atol=1e-5)  # pybullet: float32-ish
    finally:
        p.disconnect(client)


def test_palm_fk_applies_the_tool_offset():
    off = np.eye(4)
    off[:3, 3] = [0.0, 0.0, 0.1]
    k = ArmKinematics(off)
    np.testing.assert_allclose(k.palm_fk(UR5E_HOME), k.fk(UR5E_HOME) @ off)


def _reachable_palm_targets(kin, n, rng):
    """Palm poses in front of the robot, palm facing forward or down."""
    T = np.zeros((n, 4, 4))
    T[:, 3, 3] = 1
    for i in range(n):
        pos = [rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.1, 0.5)]
        z = np.array([1.0, 0, 0]) if i % 2 else np.array([0, 0, -1.0])
        yaw = rng.uniform(-np.pi, np.pi)
        x = np.cross(z, [0, 0, 1.0]) if i % 2 else np.array([1.0, 0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        x = c * x + s * np.cross(z, x)
        T[i, :3, 0], T[i, :3, 1], T[i, :3, 2], T[i, :3, 3] = x, np.cross(z, x), z, pos
    return T


def test_ik_round_trip_for_reachable_palm_poses():
    mount = np.eye(4)
    mount[:3, 3] = [0.0, 0.0, 0.06]
    mount[:3, :3] = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], float)
    k = ArmKinematics(mount)
    T = _reachable_palm_targets(k, 24, np.random.default_rng(3))
    q, ok = k.ik(T)
    assert q.shape == (24, 6) and ok.shape == (24,)
    assert ok.all()
    pos, rot = pose_error(k.palm_fk(q), T)
    assert pos.max() < 1e-3 and rot.max() < 1e-2
    assert k.within_limits(q).all()
    assert np.all(np.abs(q[:, 2]) <= np.pi + 1e-9)  # elbow limit


def test_ik_with_seed_stays_near_the_seed(kin):
    T0 = kin.fk(UR5E_HOME)
    T1 = T0.copy()
    T1[0, :3, 3] += [0.01, -0.01, 0.005]
    q, ok = kin.ik(T1, seed=UR5E_HOME, frame="tool0")
    assert ok[0]
    assert np.abs(q[0] - UR5E_HOME).max() < 0.1


def test_ik_says_not_ok_for_a_pose_3_m_away(kin):
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.3]
    q, ok = kin.ik(T[None])
    assert not ok[0]
    assert kin.within_limits(q).all()
    _q2, ok2 = kin.ik(T[None], seed=UR5E_HOME)
    assert not ok2[0]


def test_ik_survives_an_iterate_on_a_singularity(kin):
    # Two targets and their starts from a benchmark decision (box-big, palm-rolling,
    # ideal sensing, trial 0): one start converges onto a singular configuration with
    # zero error while the other target still iterates, and pk's float32 solve of
    # J J^T + 1e-9 I raised for the whole batch, failing the trial.
    data = np.load(Path(__file__).parent / "data" / "ik_singular_batch.npz")
    cand, conv, _ = kin._solve_starts(data["T"], data["starts"], 50)
    assert cand.shape == data["starts"].shape
    assert conv.any(axis=1).all()
    assert np.isfinite(cand).all()


def test_ik_rejects_bad_shapes(kin):
    with pytest.raises(InputError):
        kin.ik(np.eye(3))
    with pytest.raises(InputError):
        kin.fk(np.zeros((2, 5)))
    with pytest.raises(InputError):
        kin.ik(np.eye(4)[None], frame="elbow")


def test_rotation_log_and_cache():
    R = np.array([[[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]])  # pi about x
    w = rotation_log(R)
    assert np.isclose(np.linalg.norm(w), np.pi) and abs(abs(w[0, 0]) - np.pi) < 1e-9
    assert ur5e_kinematics() is ur5e_kinematics(np.eye(4))
