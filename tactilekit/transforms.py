"""Rigid transforms: the one place rotation and pose maths is written.

Everything here is a thin layer over :class:`scipy.spatial.transform.Rotation`, which
does the numerics; this module fixes the conventions the rest of tactilekit relies on:

- Poses are (4, 4) float64 homogeneous matrices ``[[R, t], [0, 1]]`` mapping points of
  the child frame into the parent frame (``p_parent = R @ p_child + t``), or stacks
  (..., 4, 4) of them.
- Quaternions are (x, y, z, w) (scalar last), as pybullet and scipy write them.
- Angles are radians; rotation vectors are unit axis times angle in [0, pi].
- Functions take one item or a batch: a leading (...,) shape passes through.

Facing frames
-------------
:func:`facing_frame` builds the palm frame that faces a surface point: its z axis is the
*inward* direction ``-normal`` (the way the palm travels to touch the point), its origin
is ``point + standoff * normal``. The yaw about that z axis is measured from the
**reference axis**: world +z projected onto the palm plane, or world +x projected onto
it when the approach is within about 25.8 deg of vertical (``|normal_z| >= 0.9``, where
the projection of +z would be short and ill-conditioned). Yaw is right-handed about the
frame's z: at ``yaw = 0`` palm x is the reference axis, at ``yaw = pi/2`` palm x is
``z cross reference``. For a side approach, yaw 0 therefore points palm x (the Inspire
hand's fingers) up.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from .errors import InputError

__all__ = [
    "FACING_VERTICAL_COS",
    "axis_angle",
    "axis_rotation",
    "facing_frame",
    "invert_pose",
    "make_pose",
    "matrix_to_quat",
    "matrix_to_rpy",
    "pose_from_quat",
    "quat_to_matrix",
    "quat_to_rows",
    "random_rotations",
    "rotation_about",
    "rotation_log",
    "rotvec_to_matrix",
    "rows_to_quat",
    "rpy_to_matrix",
    "transform_points",
]

# |normal . world z| at or above this switches the facing frame's yaw reference from
# world +z to world +x (see the module docstring).
FACING_VERTICAL_COS = 0.9

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

# Matrices given to this module are rotations already (FK, pybullet, our own builders);
# scipy >= 1.15 otherwise re-orthonormalises each with an SVD first, which made one
# matrix -> quaternion 90 us instead of 24 (the simulator converts every step).
_VALID = (
    {"assume_valid": True}
    if "assume_valid" in inspect.signature(Rotation.from_matrix).parameters
    else {}
)


def _from_matrix(R: np.ndarray) -> Rotation:
    return Rotation.from_matrix(R, **_VALID)


def _batch_rot(fn, arr: np.ndarray, tail: int) -> np.ndarray:
    """Apply ``fn`` (a scipy constructor + getter) to ``arr`` with any leading shape."""
    lead = arr.shape[: arr.ndim - tail]
    flat = arr.reshape(-1, *arr.shape[arr.ndim - tail :])
    out = fn(flat)
    return out.reshape(*lead, *out.shape[1:])


def make_pose(R: ArrayLike | None = None, t: ArrayLike | None = None) -> NDArray:
    """Homogeneous poses from rotations and translations.

    Parameters
    ----------
    R : (..., 3, 3) float64, optional
        Rotation matrices; identity when omitted.
    t : (..., 3) float64, optional
        Translations, m; zero when omitted. ``R`` and ``t`` broadcast.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    R = np.eye(3) if R is None else np.asarray(R, np.float64)
    t = np.zeros(3) if t is None else np.asarray(t, np.float64)
    lead = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*lead, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: ArrayLike) -> NDArray:
    """Inverse of rigid poses ``T : (..., 4, 4)`` (``R^T, -R^T t``), same shape."""
    T = np.asarray(T, np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def transform_points(T: ArrayLike, points: ArrayLike) -> NDArray:
    """Apply poses to points.

    Parameters
    ----------
    T : (4, 4) or (..., 4, 4) float64
        One pose for every point, or one per point (broadcast against ``points``).
    points : (..., 3) float64

    Returns
    -------
    points : (..., 3) float64
    """
    T = np.asarray(T, np.float64)
    p = np.asarray(points, np.float64)
    if T.ndim == 2:
        # einsum rather than @, which a multithreaded BLAS makes slow for skinny products
        return np.einsum("...j,kj->...k", p, T[:3, :3]) + T[:3, 3]
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def quat_to_matrix(q: ArrayLike) -> NDArray:
    """Rotation matrices ``(..., 3, 3)`` of (x, y, z, w) quaternions ``q : (..., 4)``.

    Quaternions are normalised first, so a float32 round trip is harmless.
    """
    q = np.asarray(q, np.float64)
    return _batch_rot(lambda a: Rotation.from_quat(a).as_matrix(), q, 1)


def matrix_to_quat(R: ArrayLike) -> NDArray:
    """(x, y, z, w) unit quaternions ``(..., 4)`` of rotation matrices ``R : (..., 3, 3)``.

    The sign is scipy's canonical one (w >= 0).
    """
    R = np.asarray(R, np.float64)
    q = _batch_rot(lambda a: _from_matrix(a).as_quat(), R, 2)
    # scipy >= 1.11 has as_quat(canonical=True); this keeps scipy 1.10 working
    return np.where(q[..., 3:] < 0, -q, q)


def pose_from_quat(position: ArrayLike, quat: ArrayLike) -> NDArray:
    """Poses ``(..., 4, 4)`` from positions ``(..., 3)`` and (x, y, z, w) quats ``(..., 4)``."""
    return make_pose(quat_to_matrix(quat), position)


def rotvec_to_matrix(rotvec: ArrayLike) -> NDArray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``rotvec : (..., 3)``, rad."""
    w = np.asarray(rotvec, np.float64)
    return _batch_rot(lambda a: Rotation.from_rotvec(a).as_matrix(), w, 1)


def rotation_log(R: ArrayLike) -> NDArray:
    """Rotation vectors ``(..., 3)`` (unit axis times angle in [0, pi]) of ``R : (..., 3, 3)``."""
    R = np.asarray(R, np.float64)
    return _batch_rot(lambda a: _from_matrix(a).as_rotvec(), R, 2)


def _unit_axis(axis: str | ArrayLike) -> NDArray:
    if isinstance(axis, str):
        if axis not in _AXES:
            raise InputError(f"rotation axis must be x, y, z or a vector, got {axis!r}")
        return np.array(_AXES[axis])
    u = np.asarray(axis, np.float64)
    norm = np.linalg.norm(u) if u.shape == (3,) else 0.0
    if not np.isfinite(norm) or norm == 0:
        raise InputError(f"rotation axis must be a non-zero 3-vector, got {axis!r}")
    return u / norm


def axis_angle(axis: str | ArrayLike, angle: float) -> NDArray:
    """(3, 3) rotation by ``angle`` rad (right-handed) about ``axis``.

    Parameters
    ----------
    axis : 'x', 'y', 'z' or (3,) float64
        Need not be unit length; a zero vector is an error.
    angle : float
        rad.
    """
    return Rotation.from_rotvec(_unit_axis(axis) * float(angle)).as_matrix()


def axis_rotation(axis: str | ArrayLike, angle: float) -> NDArray:
    """(4, 4) pose rotating by ``angle`` rad about ``axis`` through the origin."""
    return make_pose(axis_angle(axis, angle))


def rotation_about(axis: str | ArrayLike, angle: float, pivot: ArrayLike) -> NDArray:
    """(4, 4) rotation by ``angle`` rad about ``axis`` through the point ``pivot : (3,)``."""
    R = axis_angle(axis, angle)
    p = np.asarray(pivot, np.float64)
    return make_pose(R, p - R @ p)


def rpy_to_matrix(rpy: ArrayLike) -> NDArray:
    """URDF roll, pitch, yaw ``(..., 3)`` rad to ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    a = np.asarray(rpy, np.float64)
    return _batch_rot(lambda x: Rotation.from_euler("xyz", x).as_matrix(), a, 1)


def matrix_to_rpy(R: ArrayLike) -> NDArray:
    """URDF roll, pitch, yaw ``(..., 3)`` rad of ``R : (..., 3, 3)`` (inverse of rpy_to_matrix)."""
    R = np.asarray(R, np.float64)
    return _batch_rot(lambda x: _from_matrix(x).as_euler("xyz"), R, 2)


def random_rotations(rng: np.random.Generator, n: int | None = None) -> NDArray:
    """Uniformly random rotation matrices (Haar measure on SO(3)).

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness, so seeded callers stay reproducible.
    n : int, optional
        How many; one (3, 3) matrix when omitted.

    Returns
    -------
    R : (3, 3) or (n, 3, 3) float64
    """
    return Rotation.random(n, random_state=rng).as_matrix()


def facing_frame(
    point: ArrayLike, normal: ArrayLike, yaw: float | ArrayLike = 0.0, standoff: float = 0.0
) -> NDArray:
    """Palm frames facing surface points against their outward normals.

    Conventions (z inward, yaw reference world +z or, near vertical, world +x) are in
    the module docstring.

    Parameters
    ----------
    point : (3,) or (n, 3) float64
        The surface points faced, m.
    normal : (3,) or (n, 3) float64
        Outward surface normals there (normalised here; zero is an error).
    yaw : float or (n,) float64
        Rotation about the frame's z from the reference axis, rad.
    standoff : float
        Distance of the frame's origin from ``point`` along ``normal``, m.

    Returns
    -------
    T : (4, 4) or (n, 4, 4) float64
        Columns x, y, z, origin; z = -normal, y = z cross x.
    """
    n = np.asarray(normal, np.float64)
    p = np.asarray(point, np.float64)
    single = n.ndim == 1
    n2 = np.atleast_2d(n)
    p2 = np.atleast_2d(p)
    if n2.ndim != 2 or n2.shape[1] != 3 or p2.shape[1:] != (3,) or len(p2) not in (1, len(n2)):
        raise InputError(f"facing_frame needs (n, 3) points and normals, got {p.shape}, {n.shape}")
    p2 = np.broadcast_to(p2, n2.shape)
    norm = np.linalg.norm(n2, axis=1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise InputError("facing_frame needs non-zero, finite normals")
    z = -n2 / norm
    vertical = np.abs(z[:, 2:3]) >= FACING_VERTICAL_COS
    ref = np.where(vertical, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    x0 = ref - np.sum(ref * z, axis=1, keepdims=True) * z
    x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
    y0 = np.cross(z, x0)
    yaw = np.broadcast_to(np.asarray(yaw, np.float64), (len(z),))[:, None]
    x = np.cos(yaw) * x0 + np.sin(yaw) * y0
    R = np.stack([x, np.cross(z, x), z], axis=-1)
    T = make_pose(R, p2 - float(standoff) * z)
    return T[0] if single else T


def quat_to_rows(quat: tuple[float, ...] | list[float]) -> list[list[float]]:
    """The rotation (3 rows) of the (x, y, z, w) quaternion ``quat``: the same operations,
    in the same order, as scipy's ``Rotation.from_quat(quat).as_matrix()`` (normalise,
    then the product formula), so the same floats; on Python floats, which for one
    rotation is over 10x cheaper than the scipy call (issue 14: the arm's tool flange
    pose is read once per state a planner checks)."""
    x, y, z, w = quat
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0:  # scipy's error (NaN joints give a NaN quaternion)
        raise ValueError("Found zero norm quaternions in `quat`.")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return [
        [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
        [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
        [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2],
    ]


def rows_to_quat(m: list[list[float]]) -> list[float]:
    """The (x, y, z, w) quaternion, w >= 0, of the rotation in the first 3 rows and
    columns of ``m``: the same operations, in the same order, as
    :func:`tactilekit.transforms.matrix_to_quat` (scipy's ``from_matrix``: the largest of
    the diagonal and the trace picks the formula, then normalise; then the sign), so the
    same floats, for a fraction of its cost."""
    m00, m01, m02 = m[0][0], m[0][1], m[0][2]
    m10, m11, m12 = m[1][0], m[1][1], m[1][2]
    m20, m21, m22 = m[2][0], m[2][1], m[2][2]
    trace = m00 + m11 + m22
    # scipy's argmax: the first of the largest
    choice, best = 0, m00
    if m11 > best:
        choice, best = 1, m11
    if m22 > best:
        choice, best = 2, m22
    if trace > best:
        choice = 3
    if choice == 3:
        q = [m21 - m12, m02 - m20, m10 - m01, 1 + trace]
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1 - trace + 2 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
        q[3] = m[k][j] - m[j][k]
    x, y, z, w = q
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return [-x, -y, -z, -w] if w < 0 else [x, y, z, w]
