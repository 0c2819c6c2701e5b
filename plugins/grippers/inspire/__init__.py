"""The ``inspire`` gripper: an Inspire RH56DFTP-style tactile right hand from primitives."""

from __future__ import annotations

from tactilekit import hookimpl

from .model import InspireHand

__all__ = ["InspireHand"]


@hookimpl
def tactilekit_register_grippers(register):
    register(
        "inspire",
        InspireHand,
        "Inspire RH56DFTP-style tactile right hand: 6 DOF, 1062 taxels, tactile palm",
        aliases=("rh56",),
    )
