"""The ``parallel-jaw`` gripper: a 2F-85-like two-finger gripper with tactile jaw pads."""

from __future__ import annotations

from tactilekit import hookimpl

from .model import ParallelJaw

__all__ = ["ParallelJaw"]


@hookimpl
def tactilekit_register_grippers(register):
    register(
        "parallel-jaw",
        ParallelJaw,
        "Two-finger parallel gripper (2F-85-like, 85 mm stroke), 16 x 8 pad per jaw, no palm",
    )
