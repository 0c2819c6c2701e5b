"""check_gripper enforces the documented palm-frame rule on grippers with a palm."""

from __future__ import annotations

import numpy as np
import pytest
from tactilekit_plugins.grippers.inspire import InspireHand

from tactilekit.testing import check_gripper
from tactilekit.transforms import axis_angle, make_pose


class TurnedPalm(InspireHand):
    """The palm frame turned by ``angle`` about its y axis, then moved by ``shift``."""

    name = "turned-palm"

    def __init__(self, angle: float = 0.0, shift: tuple[float, float, float] = (0, 0, 0)):
        self.angle, self.shift = angle, shift

    def palm_frame(self) -> np.ndarray:
        return super().palm_frame() @ make_pose(axis_angle("y", self.angle), self.shift)


def test_the_builtin_frame_passes_and_the_origin_may_move_along_the_face():
    check_gripper(TurnedPalm())
    check_gripper(TurnedPalm(shift=(0.01, 0.0, 0.0)))  # 1 cm along the hand axis


def test_a_palm_z_that_is_not_the_palm_normal_is_refused():
    with pytest.raises(AssertionError, match="point along palm_frame"):
        check_gripper(TurnedPalm(angle=np.pi))  # z into the hand
    with pytest.raises(AssertionError, match="point along palm_frame"):
        check_gripper(TurnedPalm(angle=np.pi / 2))  # z along the fingers (the old docstring)


def test_a_palm_origin_off_the_palm_face_is_refused():
    with pytest.raises(
        AssertionError, match=r"origin must lie on the palm's tactile face.*-10\.0 mm"
    ):
        check_gripper(TurnedPalm(shift=(0.0, 0.0, 0.01)))  # 1 cm in front of the palm


def test_a_mirrored_palm_frame_is_refused():
    class Mirrored(InspireHand):
        def palm_frame(self):
            T = super().palm_frame()
            T[:3, 1] *= -1  # y = x cross z: left-handed
            return T

    with pytest.raises(AssertionError, match="reflection"):
        check_gripper(Mirrored())
