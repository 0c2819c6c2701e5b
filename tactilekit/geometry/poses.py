"""4x4 homogeneous poses: checks and the few constructors the geometry code needs."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactilekit.errors import InputError

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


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
    if isinstance(axis, str):
        if axis not in _AXES:
            raise InputError(f"rotation axis must be x, y, z or a vector, got {axis!r}")
        axis = _AXES[axis]
    u = np.asarray(axis, dtype=np.float64)
    norm = np.linalg.norm(u)
    if u.shape != (3,) or not np.isfinite(norm) or norm == 0:
        raise InputError(f"rotation axis must be a non-zero 3-vector, got {axis!r}")
    u = u / norm
    a = np.deg2rad(degrees)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)
    return T


def translation(offset: ArrayLike) -> NDArray:
    """Pose translating by ``offset : (3,) float64`` metres."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(offset, dtype=np.float64).reshape(3)
    return T


def transform_points(pose: NDArray, points: ArrayLike) -> NDArray:
    """Apply ``pose : (4, 4)`` to ``points : (..., 3) float64``; returns the same shape."""
    p = np.asarray(points, dtype=np.float64)
    # einsum rather than @, which a multithreaded BLAS makes slow for skinny products
    return np.einsum("...j,kj->...k", p, pose[:3, :3]) + pose[:3, 3]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : (..., 4) float64
        (x, y, z, w), as pybullet and scipy write them.

    Returns
    -------
    R : (..., 3, 3) float64
    """
    q = np.asarray(q, np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (yy + zz)
    R[..., 0, 1] = 2 * (xy - wz)
    R[..., 0, 2] = 2 * (xz + wy)
    R[..., 1, 0] = 2 * (xy + wz)
    R[..., 1, 1] = 1 - 2 * (xx + zz)
    R[..., 1, 2] = 2 * (yz - wx)
    R[..., 2, 0] = 2 * (xz - wy)
    R[..., 2, 1] = 2 * (yz + wx)
    R[..., 2, 2] = 1 - 2 * (xx + yy)
    return R
