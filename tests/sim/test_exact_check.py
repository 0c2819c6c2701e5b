"""The exact (pybullet) validity check: ``SimArm.is_valid(screened=True)`` skips the
sphere screen and gives the same answers."""

import numpy as np
import pytest

from tactilekit.geometry.catalogue import load_object
from tactilekit.plugins import create
from tactilekit.sim import collision
from tactilekit.sim.scene import make_robot
from tactilekit.testing import near_object_configurations


@pytest.fixture(scope="module")
def robot():
    r = make_robot(load_object("box-big"), create("gripper", "inspire"), arm="ur5e")
    yield r
    r.close()


@pytest.mark.parametrize("hand_object", [True, False])
def test_screened_states_get_the_same_answers_without_the_sphere_model(
    robot, hand_object, monkeypatch
):
    arm = robot.arm
    q0 = arm.joint_positions()
    Q = near_object_configurations(robot, 400, np.random.default_rng(5))
    rejected = Q[~arm.is_valid_fast(Q, hand_object)]
    assert len(rejected) > 50
    expected = collision.is_valid(robot.world, rejected, hand_object=hand_object)
    assert expected.any() and not expected.all()  # near misses and real collisions
    asked = []
    real = type(arm.spheres).check
    monkeypatch.setattr(
        type(arm.spheres), "check", lambda self, *a, **k: asked.append(a) or real(self, *a, **k)
    )
    got = arm.is_valid(rejected, hand_object, screened=True)
    assert not asked
    np.testing.assert_array_equal(got, expected)
    # on states the model would clear too: the same answers, from pybullet alone
    np.testing.assert_array_equal(
        arm.is_valid(Q, hand_object, screened=True), arm.is_valid(Q, hand_object)
    )
    np.testing.assert_array_equal(arm.joint_positions(), q0)


def test_states_the_fast_check_just_rejected_skip_the_sphere_model(robot, monkeypatch):
    # the planner's path: is_valid_fast on a segment, then is_valid on its rejects
    # (PlanningProblem.is_valid takes no flag); same answers, the model asked once
    arm = robot.arm
    Q = near_object_configurations(robot, 300, np.random.default_rng(6))
    ok = arm.is_valid_fast(Q)
    rejected = Q[~ok]
    expected = collision.is_valid(robot.world, rejected)
    asked = []
    real = type(arm.spheres).check
    monkeypatch.setattr(
        type(arm.spheres),
        "check",
        lambda self, *a, **k: asked.append(len(a[0])) or real(self, *a, **k),
    )
    np.testing.assert_array_equal(arm.is_valid(rejected), expected)
    np.testing.assert_array_equal(arm.is_valid(rejected[::-1][:3]), expected[::-1][:3])
    assert asked == []
    # a state it cleared, another margin, other fingers: the model is asked again
    np.testing.assert_array_equal(arm.is_valid(Q[:20]), collision.is_valid(robot.world, Q[:20]))
    np.testing.assert_array_equal(
        arm.is_valid(rejected, margin=0.003), collision.is_valid(robot.world, rejected, 0.003)
    )
    groups = list(robot.groups)
    robot.set_actuation({g: 0.5 for g in groups})
    try:
        np.testing.assert_array_equal(
            arm.is_valid(rejected), collision.is_valid(robot.world, rejected)
        )
    finally:
        robot.set_actuation({g: 0.0 for g in groups})
    assert asked == [20, len(rejected), len(rejected)]
