"""Joint-space helpers shared by planners: densify, check and time a path."""

from __future__ import annotations

import numpy as np

from .interfaces import PlanningProblem
from .types import Trajectory

#: Joint speed used to time planned paths when the problem does not say, rad/s
#: (a third of the UR5e's 180 deg/s: a calm, safe speed near an object).
DEFAULT_JOINT_SPEED = 1.0


def densify(waypoints: np.ndarray, resolution: float) -> np.ndarray:
    """Insert states so no two consecutive ones differ by more than ``resolution``.

    Parameters
    ----------
    waypoints : (t, j) float64
    resolution : float
        Largest allowed step in max-norm, rad.

    Returns
    -------
    dense : (u, j) float64
        Starts and ends with the same states as ``waypoints``.
    """
    w = np.asarray(waypoints, np.float64)
    if len(w) < 2:
        return w.copy()
    steps = np.maximum(1, np.ceil(np.abs(np.diff(w, axis=0)).max(axis=1) / resolution)).astype(int)
    parts = [w[i] + (w[i + 1] - w[i]) * (np.arange(s)[:, None] / s) for i, s in enumerate(steps)]
    return np.vstack([*parts, w[-1:]])


def first_invalid(problem: PlanningProblem, waypoints: np.ndarray) -> int | None:
    """Index into the densified path of the first invalid state, or None if all valid.

    Checks joint limits and ``problem.is_valid`` at ``problem.resolution``; planners run
    this on their final answer because sampling planners check motions more coarsely.
    """
    dense = densify(waypoints, problem.resolution)
    inside = np.all((dense >= problem.lower - 1e-9) & (dense <= problem.upper + 1e-9), axis=1)
    ok = inside.copy()
    ok[inside] = np.asarray(problem.is_valid(dense[inside]), bool)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if len(bad) else None


def time_parametrize(
    joint_names: tuple[str, ...], waypoints: np.ndarray, speed: float = DEFAULT_JOINT_SPEED
) -> Trajectory:
    """Time ``waypoints`` (t, j) so the fastest joint moves at ``speed`` rad/s."""
    w = np.asarray(waypoints, np.float64)
    dt = np.abs(np.diff(w, axis=0)).max(axis=1) / speed if len(w) > 1 else np.zeros(0)
    return Trajectory(joint_names, w, np.concatenate([[0.0], np.cumsum(dt)]))
