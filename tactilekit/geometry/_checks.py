"""Input checks shared by the geometry modules (one-line :class:`InputError` messages)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactilekit.errors import InputError


def as_cloud(points: ArrayLike, name: str = "points", allow_empty: bool = False) -> NDArray:
    """Return ``points`` as a finite ``(n, 3) float64`` array or raise :class:`InputError`.

    Parameters
    ----------
    points : (n, 3) array-like
      The cloud to check.
    name : str
      What to call it in the message.
    allow_empty : bool
      Accept ``n == 0``.

    Returns
    -------
    cloud : (n, 3) float64
    """
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an (n, 3) array of numbers: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        if arr.size == 0 and allow_empty:
            return np.zeros((0, 3))
        raise InputError(f"{name} must have shape (n, 3), got {arr.shape}")
    if len(arr) == 0 and not allow_empty:
        raise InputError(f"{name} is empty (0 points)")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise InputError(f"{name} has {bad} point(s) with NaN or infinite coordinates")
    return arr


def as_query(points: ArrayLike) -> NDArray:
    """Return query points as a float64 array of shape ``(..., 3)``.

    Queries are on the hot path of the simulator, so only the shape is checked: NaN in
    gives NaN out.
    """
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise InputError(f"query points must have shape (n, 3), got {arr.shape}")
    return arr


def positive_lengths(values: ArrayLike, count: int, what: str) -> NDArray:
    """Return ``count`` strictly positive finite lengths as read-only float64 or raise.

    Read-only because a shape keeps them as its dimensions: its placed copies
    (``with_pose``) share the array, and values derived from it once (half extents,
    "is a sphere") must stay true.
    """
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {count} positive numbers, got {values!r}") from None
    if arr.size != count:
        raise InputError(f"{what} must be {count} positive numbers, got {arr.size}")
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise InputError(f"{what} must be positive and finite, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr
