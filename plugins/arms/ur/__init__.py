"""Universal Robots arms through ur_rtde (imported only when a connection is made)."""

from __future__ import annotations

from .rtde import ProtectiveStop, URArm

__all__ = ["ProtectiveStop", "URArm"]
