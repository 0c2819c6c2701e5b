"""Analytic primitives: signed distances, normals, sampling, meshes, poses."""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.geometry import (
    Box,
    Cylinder,
    Ellipsoid,
    Sphere,
    get_object,
    object_names,
    rotation,
    translation,
)


def _near_surface(shape, n, rng, band=0.01):
    """Points within ``band`` of the surface, both sides, along the normals."""
    p, nrm = shape.sample_surface(n, rng)
    return p + nrm * rng.uniform(-band, band, (n, 1))


# -- known values ---------------------------------------------------------------------


def test_sphere_values_exact():
    s = Sphere(0.03)
    pts = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.05, 0], [0.01, 0.02, -0.02]])
    np.testing.assert_allclose(s.sdf(pts), [-0.03, 0.0, 0.02, 0.03 - 0.03], atol=1e-15)
    np.testing.assert_allclose(s.normals_at([[0, 0.05, 0]]), [[0, 1, 0]], atol=1e-15)


def test_ellipsoid_values_on_axes():
    e = Ellipsoid((0.03, 0.04, 0.05))
    pts = np.array(
        [[0.0, 0, 0], [0.03, 0, 0], [0.05, 0, 0], [0, 0, 0.06], [0, 0.039, 0], [0, 0, -0.045]]
    )
    # the centre's nearest surface point is the end of the shortest axis
    np.testing.assert_allclose(e.sdf(pts), [-0.03, 0, 0.02, 0.01, -0.001, -0.005], atol=1e-12)
    np.testing.assert_allclose(e.normals_at(pts[[2, 3]]), [[1, 0, 0], [0, 0, 1]], atol=1e-9)


def test_box_values_exact():
    b = Box((0.06, 0.09, 0.04))
    pts = np.array(
        [
            [0, 0, 0],  # centre: nearest face is z at 0.02
            [0.03, 0, 0],  # on a face
            [0.05, 0, 0],  # outside a face
            [0.04, 0.055, 0],  # outside an edge: hypot(0.01, 0.01)
            [0.04, 0.055, 0.03],  # outside a corner
            [0.025, 0, 0.0],  # inside near the x face
        ]
    )
    expect = [-0.02, 0.0, 0.02, np.hypot(0.01, 0.01), np.sqrt(3) * 0.01, -0.005]
    np.testing.assert_allclose(b.sdf(pts), expect, atol=1e-15)
    n = b.normals_at(pts[[2, 3, 5]])
    np.testing.assert_allclose(n, [[1, 0, 0], [np.sqrt(0.5), np.sqrt(0.5), 0], [1, 0, 0]])


def test_cylinder_values_exact():
    c = Cylinder(0.025, 0.08)
    pts = np.array(
        [
            [0, 0, 0],  # centre: side at 25 mm, caps at 40 mm
            [0, 0.025, 0.0],
            [0.035, 0, 0],
            [0, 0, 0.05],
            [0.035, 0, 0.05],  # outside the rim
            [0, 0, 0.035],  # inside, nearer the cap
        ]
    )
    expect = [-0.025, 0.0, 0.01, 0.01, np.hypot(0.01, 0.01), -0.005]
    np.testing.assert_allclose(c.sdf(pts), expect, atol=1e-15)
    np.testing.assert_allclose(c.normals_at(pts[[2, 3, 5]]), [[1, 0, 0], [0, 0, 1], [0, 0, 1]])


def test_elliptic_cylinder_values():
    c = Cylinder((0.025, 0.0375), 0.08)
    pts = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.04, 0], [0, 0.0375, 0.05]])
    np.testing.assert_allclose(c.sdf(pts), [-0.025, 0.005, 0.0025, 0.01], atol=1e-12)


def test_rotated_pose_moves_the_field():
    # a box 100 mm long in x, turned 90 deg about z and moved: long along y at (1, 2, 0)
    b = Box((0.1, 0.02, 0.02), pose=translation([1.0, 2.0, 0.0]) @ rotation("z", 90))
    assert b.sdf([[1.0, 2.045, 0.0]]) < 0  # inside along the world y axis
    assert b.sdf([[1.045, 2.0, 0.0]]) > 0
    np.testing.assert_allclose(b.sdf([[1.0, 2.06, 0.0]]), [0.01], atol=1e-12)
    np.testing.assert_allclose(b.normals_at([[1.0, 2.06, 0.0]]), [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(b.bounds, [[0.99, 1.95, -0.01], [1.01, 2.05, 0.01]], atol=1e-12)


def test_orientation_survives_with_pose():
    e = Ellipsoid((0.02, 0.02, 0.05), orientation=rotation("x", 90))  # long axis now -y
    placed = e.with_pose(translation([0.5, 0, 0.1]))
    np.testing.assert_allclose(
        placed.sdf([[0.5, -0.05, 0.1], [0.5, 0, 0.15]]), [0, 0.03], atol=1e-12
    )
    np.testing.assert_allclose(placed.pose, translation([0.5, 0, 0.1]))
    assert placed.size == pytest.approx(e.size)
    moved = placed.transformed(translation([0, 0, 0.1]))
    np.testing.assert_allclose(moved.pose[:3, 3], [0.5, 0, 0.2])


def test_sdf_accepts_any_leading_shape():
    s = Sphere(0.01)
    grid = np.zeros((4, 5, 3))
    assert s.sdf(grid).shape == (4, 5)
    assert s.sdf([0.0, 0.0, 0.02]).shape == ()
    assert s.sdf(np.zeros((0, 3))).shape == (0,)
    with pytest.raises(InputError, match=r"\(n, 3\)"):
        s.sdf(np.zeros((4, 2)))


def test_bad_parameters_raise():
    with pytest.raises(InputError, match="positive"):
        Box((0.1, -0.1, 0.1))
    with pytest.raises(InputError, match="3 positive numbers"):
        Ellipsoid((0.1, 0.1))
    with pytest.raises(InputError, match="orthonormal"):
        Sphere(0.1, pose=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(InputError, match="4, 4"):
        Sphere(0.1, pose=np.eye(3))
    with pytest.raises(TypeError, match="Generator"):
        Sphere(0.1).sample_surface(10, 0)


# -- accuracy against dense meshes ----------------------------------------------------


@pytest.mark.parametrize("name", ["ball-dr", "cylinder-dr", "cylinder-big", "box-dr"])
def test_distance_matches_dense_mesh(name, mesh_distance):
    """Within 10 mm of the surface, |sdf - mesh distance| < 0.05 mm (catalogue sizes)."""
    shape = get_object(name)
    if isinstance(shape, Ellipsoid):
        dense = Ellipsoid(shape.radii, orientation=shape.orientation, subdivisions=6).to_mesh()
        k = 64  # a uniform icosphere: the nearest centroids hold the closest face
    elif isinstance(shape, Cylinder):
        dense = Cylinder(
            shape.radii, shape.height, orientation=shape.orientation, sections=1024
        ).to_mesh()
        k = None  # long side strips and cap fans: brute force
    else:
        dense, k = shape.to_mesh(), None
    rng = np.random.default_rng(3)
    q = _near_surface(shape, 300, rng)
    ref = mesh_distance(dense, q, k=k, sign=shape.sdf)
    err = np.abs(shape.sdf(q) - ref)
    assert err.max() < 5e-5, f"{name}: max error {err.max() * 1e3:.4f} mm"


def test_ellipsoid_closest_point_conditions():
    """Deep inside too: the returned distance is that of a true closest point."""
    e = Ellipsoid((0.01, 0.03, 0.06))  # aspect 6, harder than the catalogue
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.08, 0.08, (20000, 3))
    d, n = e.sdf_and_normals(q)
    foot = q - d[:, None] * n  # back along the gradient to the surface
    np.testing.assert_allclose(((foot / e.radii) ** 2).sum(axis=1), 1.0, atol=1e-9)
    # the normal at the foot point is n (so q - foot is along the surface normal)
    nf = foot / e.radii**2
    nf /= np.linalg.norm(nf, axis=1, keepdims=True)
    np.testing.assert_allclose(nf, n, atol=1e-7)
    # and it is the nearest such point: no dense surface sample is closer
    s, _ = e.sample_surface(200_000, rng)
    from scipy.spatial import cKDTree

    dmin, _ = cKDTree(s).query(q[:2000])
    assert (np.abs(d[:2000]) <= dmin + 1e-9).all()


# -- sampling, normals, meshes ---------------------------------------------------------


@pytest.mark.parametrize("name", object_names())
def test_samples_on_surface_with_matching_normals(name):
    shape = get_object(name).with_pose(translation([0.3, -0.2, 0.1]) @ rotation("z", 30))
    rng = np.random.default_rng(1)
    p, n = shape.sample_surface(2000, rng)
    d, g = shape.sdf_and_normals(p)
    assert p.shape == n.shape == (2000, 3)
    assert np.abs(d).max() < 1e-12
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # the box's edges have two normals; all other samples must agree
    agree = (g * n).sum(axis=1)
    assert np.quantile(agree, 0.999) > 1 - 1e-9 and np.median(agree) > 1 - 1e-12
    assert np.allclose(shape.normals_at(p), g)


def test_sampling_is_uniform_by_area():
    # 60 x 90 x 30 box: area per face pair 2*(90*30), 2*(60*30), 2*(60*90)
    b = Box((0.06, 0.09, 0.03))
    _, n = b.sample_surface(60000, np.random.default_rng(2))
    frac = np.abs(n).mean(axis=0)  # fraction of samples on x, y, z faces
    area = np.array([90 * 30, 60 * 30, 60 * 90], float)
    np.testing.assert_allclose(frac, area / area.sum(), atol=0.01)
    # ellipsoid: compare the mean of |z| with a fine mesh's area-weighted mean
    e = Ellipsoid((0.02, 0.03, 0.06))
    p, _ = e.sample_surface(60000, np.random.default_rng(3))
    m = Ellipsoid(e.radii, subdivisions=6).to_mesh()
    ref = np.average(np.abs(m.triangles_center[:, 2]), weights=m.area_faces)
    assert np.abs(p[:, 2]).mean() == pytest.approx(ref, rel=0.01)


def test_sampling_reproducible_from_seed():
    c = get_object("cylinder-dr")
    a, _ = c.sample_surface(100, np.random.default_rng(7))
    b, _ = c.sample_surface(100, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", object_names())
def test_mesh_watertight_and_matches_sdf(name):
    shape = get_object(name).with_pose(translation([0.1, 0.2, 0.3]))
    mesh = shape.to_mesh()
    assert mesh.is_watertight and mesh.volume > 0
    # vertices lie on the analytic surface (within the box/cylinder exactness)
    assert np.abs(shape.sdf(mesh.vertices)).max() < 1e-9
    np.testing.assert_allclose(mesh.bounds, shape.bounds, atol=2e-4)


def test_size_and_dimensions():
    b = get_object("box-dr")
    assert b.size == pytest.approx(np.sqrt(0.06**2 + 0.09**2 + 0.06**2))
    assert b.dimensions == pytest.approx({"w": 0.06, "l": 0.09, "h": 0.06})
    assert b.category == "box" and b.name == "box-dr"
    assert get_object("ball-small").dimensions == {"r": 0.03}
    assert get_object("cylinder-dr").dimensions == pytest.approx(
        {"rx": 0.025, "ry": 0.0375, "h": 0.08}
    )
