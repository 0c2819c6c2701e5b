"""The paper's three contact modes (section IV-B), driving any :class:`Robot`.

Each starts with the approach of :meth:`ContactMode.run`: a linear move along the palm
normal until the first taxel touches. Then:

- ``grasp-release``: a power grasp (every finger group closes on its own until it
  touches or stalls), then release. Discrete contacts.
- ``finger-grazing``: the fingers close onto the object, then keep curling under
  torque control while the arm retracts along the palm normal: the fingertips slide
  over the surface (sliding contacts).
- ``palm-rolling``: fingers stay open; the palm rolls on the object under force
  control, +-30 deg about the gripper axis and then a 30 deg forward pitch about the
  palm's lateral axis (rolling contacts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tactilekit import hookimpl
from tactilekit.hookspecs import Register
from tactilekit.interfaces import ContactMode, Robot

TACTILEKIT_PLUGIN_API = "1.0"


def _contact_pivot(robot: Robot) -> np.ndarray:
    """Where the palm touches now (the centroid of the contacts), else the palm origin."""
    frame = robot.read_tactile()
    return frame.points.mean(axis=0) if len(frame) else robot.palm_pose()[:3, 3]


class GraspRelease(ContactMode):
    """Power grasp, then release: the paper's baseline, discrete contacts."""

    name = "grasp-release"
    requires = frozenset({"fingers", "power-grasp"})

    def interact(self, robot: Robot, rng: np.random.Generator) -> dict[str, Any]:
        closure = robot.close_until_contact()
        robot.open_hand()
        return {"closure": closure}


class FingerGrazing(ContactMode):
    """Fingers curl under torque control while the arm retracts: sliding contacts.

    Parameters
    ----------
    retract : float
        How far the palm backs off along its normal, m.
    """

    name = "finger-grazing"
    requires = frozenset({"fingers", "curl"})
    # The paper's best on flat faces: the fingertips sweep a large patch.
    surfaces = frozenset({"flat"})

    def __init__(self, retract: float = 0.05):
        self.retract = retract

    def interact(self, robot: Robot, rng: np.random.Generator) -> dict[str, Any]:
        groups = [g.name for g in robot.gripper.finger_groups() if g.curls]
        closure = robot.close_until_contact(groups)
        normal = robot.palm_pose()[:3, 2]
        robot.move_keeping_contact(
            -self.retract * normal, close_groups=groups, keep_palm_contact=False
        )
        robot.open_hand()
        return {"closure": closure, "retract": self.retract}


class PalmRolling(ContactMode):
    """Open fingers; the palm rolls on the surface under force control.

    Parameters
    ----------
    roll : float
        Amplitude of the bidirectional rotation about the gripper axis, rad.
    pitch : float
        Forward pitch about the palm's lateral axis, rad.
    """

    name = "palm-rolling"
    requires = frozenset({"palm"})
    # The palm is small and concave: it rolls well on curves and poorly on flats.
    surfaces = frozenset({"curved"})

    def __init__(self, roll: float = np.deg2rad(30.0), pitch: float = np.deg2rad(30.0)):
        self.roll = roll
        self.pitch = pitch

    def interact(self, robot: Robot, rng: np.random.Generator) -> dict[str, Any]:
        robot.open_hand()
        # +roll, back through zero to -roll, and back to zero: both sides of the contact.
        for angle in (self.roll, -2.0 * self.roll, self.roll):
            axis = robot.palm_pose()[:3, 0]
            robot.move_keeping_contact(
                np.zeros(3), rotation_axis=axis, angle=angle, pivot=_contact_pivot(robot)
            )
        lateral = robot.palm_pose()[:3, 1]
        robot.move_keeping_contact(
            np.zeros(3), rotation_axis=lateral, angle=self.pitch, pivot=_contact_pivot(robot)
        )
        return {"roll": self.roll, "pitch": self.pitch}


@hookimpl
def tactilekit_register_contact_modes(register: Register) -> None:
    register(GraspRelease, aliases=("grasp",))
    register(FingerGrazing, aliases=("grazing",))
    register(PalmRolling, aliases=("rolling",))
