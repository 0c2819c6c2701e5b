"""What each contact mode asks of the robot, checked on a recording robot.

The simulator tests check that the motions do what they say; these check that each
mode is the paper's sequence (approach, then grasp / graze / roll) and refuses a
gripper it cannot run on before anything moves.
"""

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.interfaces import FingerGroup, Gripper, Robot, TaxelLayout
from tactilekit.plugins import create
from tactilekit.testing import check_contact_mode
from tactilekit.types import TactileCloud, TactileFrame, Trajectory


class Hand(Gripper):
    name = "test-hand"
    capabilities = frozenset({"fingers", "power-grasp", "curl", "palm"})

    def urdf(self):
        return "<robot name='h'><link name='base'/></robot>"

    def mount(self):
        return np.eye(4)

    def palm_frame(self):
        return np.eye(4)

    def finger_groups(self):
        return [
            FingerGroup("index", ("j1",), (0.0,), (1.0,)),
            FingerGroup("thumb_rotation", ("j2",), (0.0,), (1.0,), curls=False),
        ]

    def taxels(self):
        return TaxelLayout(["base"], [[0, 0, 0]], [[0, 0, 1]], [0], ["palm"])


class Jaw(Hand):
    name = "test-jaw"
    capabilities = frozenset({"fingers", "power-grasp"})


class RecordingRobot(Robot):
    def __init__(self, gripper, touches=True):
        self.gripper = gripper
        self.calls = []
        self.touches = touches
        self.pose = np.eye(4)
        self.pose[:3, 3] = [0.3, 0.0, 0.2]

    def palm_pose(self):
        return self.pose.copy()

    def approach_until_contact(self, direction, max_distance):
        self.calls.append(("approach", np.asarray(direction), max_distance))
        return 0.02 if self.touches else None

    def close_until_contact(self, groups=None):
        self.calls.append(("close", groups))
        return {g: 0.5 for g in groups or ["index", "thumb_rotation"]}

    def open_hand(self):
        self.calls.append(("open",))

    def move_keeping_contact(
        self,
        translation,
        rotation_axis=None,
        angle=0.0,
        pivot=None,
        close_groups=None,
        keep_palm_contact=True,
    ):
        self.calls.append(
            ("move", np.asarray(translation), rotation_axis, angle, close_groups, keep_palm_contact)
        )

    def execute(self, trajectory):
        self.calls.append(("execute", trajectory))

    def read_tactile(self):
        return TactileFrame.empty()

    def take_readings(self):
        return TactileCloud()

    def take_trajectory(self):
        return Trajectory(("a",), np.zeros((2, 1)), [0.0, 1.5])


def kinds(robot):
    return [c[0] for c in robot.calls]


def test_grasp_release_approaches_grasps_releases():
    robot = RecordingRobot(Hand())
    inter = create("contact_mode", "grasp").run(robot, 3, np.random.default_rng(0))
    assert kinds(robot) == ["approach", "close", "open"]
    np.testing.assert_allclose(robot.calls[0][1], [0, 0, 1])  # along the palm normal
    assert inter.index == 3 and inter.mode == "grasp-release" and inter.contact
    assert inter.duration == 1.5


def test_grazing_curls_while_retracting_without_palm_force_control():
    robot = RecordingRobot(Hand())
    create("contact_mode", "grazing").run(robot, 0, np.random.default_rng(0))
    assert kinds(robot) == ["approach", "close", "move", "open"]
    _, translation, _, angle, groups, keep_palm = robot.calls[2]
    assert groups == ["index"]  # the thumb's rotation DOF does not curl
    assert keep_palm is False and angle == 0.0
    assert translation[2] < 0 and np.isclose(np.linalg.norm(translation), 0.05)


def test_rolling_rolls_both_ways_then_pitches():
    robot = RecordingRobot(Hand())
    create("contact_mode", "rolling").run(robot, 0, np.random.default_rng(0))
    moves = [c for c in robot.calls if c[0] == "move"]
    rolls = [m for m in moves if np.allclose(m[2], [1, 0, 0])]
    pitches = [m for m in moves if np.allclose(m[2], [0, 1, 0])]
    assert np.isclose(sum(m[3] for m in rolls), 0.0)
    assert np.isclose(max(m[3] for m in rolls), np.deg2rad(30))
    assert len(pitches) == 1 and np.isclose(pitches[0][3], np.deg2rad(30))
    assert moves[-1] is pitches[0] and all(m[5] for m in moves)


def test_no_contact_skips_the_behaviour():
    robot = RecordingRobot(Hand(), touches=False)
    inter = create("contact_mode", "rolling").run(robot, 0, np.random.default_rng(0))
    assert kinds(robot) == ["approach"] and not inter.contact


@pytest.mark.parametrize("mode", ["grazing", "rolling"])
def test_modes_refuse_a_jaw_before_moving(mode):
    robot = RecordingRobot(Jaw())
    with pytest.raises(InputError, match="needs a gripper with"):
        create("contact_mode", mode).run(robot, 0, np.random.default_rng(0))
    assert robot.calls == []
    check_contact_mode(create("contact_mode", mode), unable=Jaw())


def test_short_and_long_names_resolve_to_the_same_mode():
    for short, full in [
        ("grasp", "grasp-release"),
        ("grazing", "finger-grazing"),
        ("rolling", "palm-rolling"),
    ]:
        assert type(create("contact_mode", short)) is type(create("contact_mode", full))
