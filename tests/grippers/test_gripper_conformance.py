"""check_gripper enforces the documented palm-frame rule on grippers with a palm."""

from __future__ import annotations

import numpy as np
import pytest
from tactilekit_plugins.grippers.inspire import InspireHand

from tactilekit.interfaces import TaxelLayout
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
    with pytest.raises(AssertionError, match="normals point along its z"):
        check_gripper(TurnedPalm(angle=np.pi))  # z into the hand
    with pytest.raises(AssertionError, match="normals point along its z"):
        check_gripper(TurnedPalm(angle=np.pi / 2))  # z along the fingers (the old docstring)


def test_a_palm_origin_off_the_palm_face_is_flagged():
    # newly documented, so a warning for one API version before it fails
    msg = r"origin must lie on the palm's tactile face.*-10\.0 mm"
    with pytest.warns(DeprecationWarning, match=msg):
        check_gripper(TurnedPalm(shift=(0.0, 0.0, 0.01)))  # 1 cm in front of the palm


def test_an_origin_away_from_the_palm_array_is_refused():
    with pytest.raises(AssertionError, match="around palm_frame"):
        check_gripper(TurnedPalm(shift=(-0.06, 0.0, 0.0)))  # 6 cm towards the wrist


class SeparatePalm(InspireHand):
    """The palm array on a link of its own, fixed to the root and turned."""

    name = "separate-palm"
    SKIN = make_pose(axis_angle("y", np.pi / 2), (0.0123, 0.0, 0.1))  # in hand_base

    def urdf(self):
        extra = (
            '<link name="palm_skin"><inertial><mass value="0.001"/><inertia ixx="1e-9"'
            ' ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial></link>'
            '<joint name="palm_skin_joint" type="fixed"><parent link="hand_base"/>'
            '<child link="palm_skin"/><origin xyz="0.0123 0 0.1"'
            ' rpy="0 1.5707963267948966 0"/></joint>'
        )
        return super().urdf().replace("</robot>", extra + "</robot>")

    def taxels(self):
        base = super().taxels()
        k = base.links == "hand_base"
        inv = np.linalg.inv(self.SKIN)
        pos, nrm, links = base.positions.copy(), base.normals.copy(), base.links.copy()
        pos[k] = pos[k] @ inv[:3, :3].T + inv[:3, 3]
        nrm[k] = nrm[k] @ inv[:3, :3].T
        links[k] = "palm_skin"
        return TaxelLayout(links, pos, nrm, base.sensor_ids, base.sensor_names)


def test_palm_taxels_on_a_link_of_their_own_are_found_through_the_kinematics():
    check_gripper(SeparatePalm())


def test_a_mirrored_palm_frame_is_refused():
    class Mirrored(InspireHand):
        def palm_frame(self):
            T = super().palm_frame()
            T[:3, 1] *= -1  # y = x cross z: left-handed
            return T

    with pytest.raises(AssertionError, match="reflection"):
        check_gripper(Mirrored())
