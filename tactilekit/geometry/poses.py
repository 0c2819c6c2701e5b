"""4x4 homogeneous poses for the geometry code: a validating check and degree-based
constructors. The maths lives in :mod:`tactilekit.transforms`; ``transform_points`` is
re-exported from there (``tactilekit.geometry`` has always offered it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactilekit.errors import InputError
from tactilekit.transforms import axis_rotation, make_pose, transform_points

__all__ = ["check_pose", "rotation", "transform_points", "translation"]


def check_pose(pose: ArrayLike | None, what: str = "pose") -> NDArray:
    """Return a validated copy of a pose.

    Parameters
    ----------
    pose : (4, 4) array-like or None
      A rigid transform (rotation with det +1, last row ``0 0 0 1``); None is identity.

    Returns
    -------
    pose : (4, 4) float64
    """
    if pose is None:
        return np.eye(4)
    try:
        T = np.array(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4):
        raise InputError(f"{what} must have shape (4, 4), got {T.shape}")
    if not np.isfinite(T).all():
        raise InputError(f"{what} has NaN or infinite entries")
    R = T[:3, :3]
    # 1e-6 accepts poses that went through float32 (pybullet, torch) and back
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError(f"{what} rotation is not orthonormal with det +1 (scaling or mirror?)")
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0)):
        raise InputError(f"{what} last row must be 0 0 0 1, got {T[3].tolist()}")
    return T


def rotation(axis: str | ArrayLike, degrees: float) -> NDArray:
    """Pose rotating by ``degrees`` about an axis through the origin.

    Parameters
    ----------
    axis : 'x', 'y', 'z' or (3,) array-like
      Rotation axis (need not be unit length).
    degrees : float
      Right-handed angle in degrees.

    Returns
    -------
    pose : (4, 4) float64
    """
    return axis_rotation(axis, np.deg2rad(degrees))


def translation(offset: ArrayLike) -> NDArray:
    """Pose translating by ``offset : (3,) float64`` metres."""
    return make_pose(t=np.asarray(offset, dtype=np.float64).reshape(3))
