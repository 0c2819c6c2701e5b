"""Small vectorised pose helpers (pybullet quaternions are (x, y, z, w))."""

from __future__ import annotations

import numpy as np

from ..geometry.poses import quat_to_matrix

__all__ = ["axis_angle_matrix", "matrix_to_quat", "pose_matrix", "quat_to_matrix", "rotation_about"]


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) unit quaternion of one rotation matrix ``R : (3, 3)``."""
    R = np.asarray(R, np.float64)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def pose_matrix(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(..., 4, 4) poses from positions (..., 3) and (x, y, z, w) quaternions (..., 4)."""
    position = np.asarray(position, np.float64)
    T = np.zeros((*position.shape[:-1], 4, 4))
    T[..., :3, :3] = quat_to_matrix(quat)
    T[..., :3, 3] = position
    T[..., 3, 3] = 1.0
    return T


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` (rad) about the unit-normalised ``axis : (3,)``."""
    u = np.asarray(axis, np.float64)
    n = np.linalg.norm(u)
    if n == 0:
        return np.eye(3)
    u = u / n
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def rotation_about(axis: np.ndarray, angle: float, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) rotation by ``angle`` about ``axis`` through the point ``pivot : (3,)``."""
    T = np.eye(4)
    R = axis_angle_matrix(axis, angle)
    p = np.asarray(pivot, np.float64)
    T[:3, :3] = R
    T[:3, 3] = p - R @ p
    return T
