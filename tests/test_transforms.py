"""tactilekit.transforms: round trips, agreement with scipy, the facing frame's axes."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tactilekit import transforms as tf
from tactilekit.errors import InputError


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _is_rotation(R):
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    return np.allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=1e-12) and np.allclose(
        np.linalg.det(R), 1.0
    )


def test_pose_inverse_and_points_round_trip(rng):
    R = tf.random_rotations(rng, 5)
    t = rng.normal(size=(5, 3))
    T = tf.make_pose(R, t)
    assert T.shape == (5, 4, 4) and np.allclose(T[:, 3], [0, 0, 0, 1])
    assert np.allclose(tf.invert_pose(T) @ T, np.eye(4), atol=1e-12)
    assert np.allclose(tf.invert_pose(T[0]), np.linalg.inv(T[0]))
    pts = rng.normal(size=(5, 3))
    moved = tf.transform_points(T, pts)  # one pose per point
    assert np.allclose(moved, np.einsum("kij,kj->ki", R, pts) + t)
    back = tf.transform_points(tf.invert_pose(T), moved)
    assert np.allclose(back, pts)
    # one pose for a cloud of any leading shape
    cloud = rng.normal(size=(2, 7, 3))
    assert np.allclose(tf.transform_points(T[0], cloud), cloud @ R[0].T + t[0])


def test_quaternions_match_scipy_and_pybullet_order(rng):
    q = Rotation.random(6, random_state=rng).as_quat()
    R = tf.quat_to_matrix(q)
    assert np.allclose(R, Rotation.from_quat(q).as_matrix())
    back = tf.matrix_to_quat(R)
    assert np.all(back[:, 3] >= 0)  # canonical sign
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0)
    # (x, y, z, w): 90 deg about z is (0, 0, sin 45, cos 45)
    q90 = tf.matrix_to_quat(tf.axis_angle("z", np.pi / 2))
    assert np.allclose(q90, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    # leading batch shapes pass through
    assert tf.quat_to_matrix(q.reshape(2, 3, 4)).shape == (2, 3, 3, 3)
    # a matrix that went through float32 (pybullet, torch) still gives a unit quaternion
    q32 = tf.matrix_to_quat(R.astype(np.float32))
    assert np.allclose(np.linalg.norm(q32, axis=1), 1.0)
    assert np.allclose(np.abs(np.sum(q32 * q, axis=1)), 1.0, atol=1e-6)
    T = tf.pose_from_quat([1.0, 2.0, 3.0], q[0])
    assert np.allclose(T[:3, :3], R[0]) and np.allclose(T[:3, 3], [1, 2, 3])


def test_axis_angle_rotvec_and_log(rng):
    # right-handed: +90 deg about z takes x to y
    assert np.allclose(tf.axis_angle("z", np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(tf.axis_angle([0, 0, 5.0], np.pi / 2), tf.axis_angle("z", np.pi / 2))
    w = rng.normal(size=(8, 3))
    w *= (rng.uniform(0, np.pi, 8) / np.linalg.norm(w, axis=1))[:, None]
    R = tf.rotvec_to_matrix(w)
    assert _is_rotation(R)
    assert np.allclose(tf.rotation_log(R), w, atol=1e-9)
    # the near-pi and identity cases that hand-written logs get wrong
    Rpi = tf.axis_angle([1, 1, 0], np.pi)
    log = tf.rotation_log(Rpi)
    assert np.isclose(np.linalg.norm(log), np.pi)
    assert np.allclose(tf.rotvec_to_matrix(log), Rpi)
    assert np.allclose(tf.rotation_log(np.eye(3)), 0.0)
    with pytest.raises(InputError):
        tf.axis_angle([0, 0, 0], 1.0)
    with pytest.raises(InputError):
        tf.axis_angle("w", 1.0)


def test_rotation_about_keeps_pivot_fixed():
    pivot = np.array([0.3, -0.2, 0.5])
    T = tf.rotation_about([0, 1, 1], 0.7, pivot)
    assert np.allclose(tf.transform_points(T, pivot), pivot)
    assert np.allclose(T[:3, :3], tf.axis_angle([0, 1, 1], 0.7))
    assert np.allclose(tf.axis_rotation("x", 0.4)[:3, :3], tf.axis_angle("x", 0.4))


def test_rpy_is_urdf_convention(rng):
    r, p, y = 0.3, -0.4, 1.1
    want = tf.axis_angle("z", y) @ tf.axis_angle("y", p) @ tf.axis_angle("x", r)
    assert np.allclose(tf.rpy_to_matrix([r, p, y]), want)
    assert np.allclose(tf.matrix_to_rpy(want), [r, p, y])


def test_random_rotations_are_seeded_and_uniform():
    a = tf.random_rotations(np.random.default_rng(3), 4000)
    b = tf.random_rotations(np.random.default_rng(3), 4000)
    assert np.array_equal(a, b)
    assert _is_rotation(a)
    assert tf.random_rotations(np.random.default_rng(3)).shape == (3, 3)
    # Haar measure: the rotated z axis is uniform on the sphere (mean ~0, E[z_i^2] = 1/3)
    z = a[:, :, 2]
    assert np.all(np.abs(z.mean(axis=0)) < 0.05)
    assert np.allclose((z**2).mean(axis=0), 1 / 3, atol=0.03)
    # and the angle has density (1 - cos a) / pi, mean pi/2 + 2/pi
    angle = np.linalg.norm(tf.rotation_log(a), axis=1)
    assert abs(angle.mean() - (np.pi / 2 + 2 / np.pi)) < 0.05


def test_facing_frame_axes_and_yaw_reference():
    point = np.array([0.1, 0.2, 0.3])
    normal = np.array([1.0, 0.0, 0.0])  # a side approach from +x
    T = tf.facing_frame(point, 2.0 * normal, yaw=0.0, standoff=0.05)
    assert _is_rotation(T[:3, :3])
    assert np.allclose(T[:3, 2], -normal)  # z into the object
    assert np.allclose(T[:3, 0], [0, 0, 1])  # yaw 0: palm x up (world +z projected)
    assert np.allclose(T[:3, 3], point + 0.05 * normal)  # origin on the normal line
    # yaw is right-handed about the frame's z
    T90 = tf.facing_frame(point, normal, yaw=np.pi / 2)
    assert np.allclose(T90[:3, 0], np.cross(T[:3, 2], T[:3, 0]))
    assert np.allclose(T90[:3, 2], T[:3, 2])
    # a tilted normal: palm x is the projection of +z, so it has a positive z part
    tilted = tf.facing_frame(point, [1.0, 0.0, 0.5], 0.0)
    assert tilted[2, 0] > 0 and abs(tilted[1, 0]) < 1e-12


@pytest.mark.parametrize("nz", [1.0, -1.0])
def test_facing_frame_vertical_normals_use_world_x(nz):
    T = tf.facing_frame(np.zeros(3), [0.0, 0.0, nz], 0.0)
    assert np.allclose(T[:3, 2], [0, 0, -nz])
    assert np.allclose(T[:3, 0], [1, 0, 0])
    assert _is_rotation(T[:3, :3])
    # just inside the switch it is still well conditioned
    n = np.array([np.sqrt(1 - 0.9**2), 0.0, 0.9])
    assert _is_rotation(tf.facing_frame(np.zeros(3), n, 0.3)[:3, :3])


def test_facing_frame_batched_matches_single(rng):
    normals = rng.normal(size=(50, 3))
    normals[0] = [0, 0, 1e-3]  # vertical, tiny: normalised, not degenerate
    points = rng.normal(size=(50, 3))
    yaw = rng.uniform(-np.pi, np.pi, 50)
    T = tf.facing_frame(points, normals, yaw, standoff=0.05)
    assert T.shape == (50, 4, 4)
    assert _is_rotation(T[:, :3, :3])
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.allclose(T[:, :3, 2], -unit)
    assert np.allclose(T[:, :3, 3], points + 0.05 * unit)
    for i in (0, 17, 49):
        assert np.allclose(T[i], tf.facing_frame(points[i], normals[i], yaw[i], 0.05))


def test_facing_frame_rejects_degenerate_normals():
    with pytest.raises(InputError, match="non-zero"):
        tf.facing_frame(np.zeros(3), np.zeros(3))
    with pytest.raises(InputError):
        tf.facing_frame(np.zeros((2, 3)), [[0, 0, 1], [np.nan, 0, 0]])
    with pytest.raises(InputError):
        tf.facing_frame(np.zeros(2), [0, 0, 1.0])
