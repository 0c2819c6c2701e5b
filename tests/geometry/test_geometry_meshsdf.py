"""MeshShape and its grid-accelerated signed distance."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tactilekit.errors import InputError
from tactilekit.geometry import Box, MeshShape, rotation, translation
from tactilekit.geometry.meshsdf import closest_on_triangles, edge_neighbours, pseudonormals


@pytest.fixture(scope="module")
def lumpy(lumpy_mesh):
    return MeshShape(lumpy_mesh, name="lumpy").prepare()


def test_triangle_routine_matches_trimesh():
    rng = np.random.default_rng(0)
    tri = rng.normal(size=(5000, 3, 3))
    p = rng.normal(size=(5000, 3)) * 2
    cp, region = closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
    ref = trimesh.triangles.closest_point(tri, p)
    np.testing.assert_allclose(cp, ref, atol=1e-12)
    assert set(np.unique(region)) == set(range(7))  # every face/edge/vertex case hit


def test_pseudonormals_and_neighbours_of_a_box():
    m = trimesh.creation.box((1.0, 1.0, 1.0))
    pn = pseudonormals(m.vertices, m.faces)
    np.testing.assert_allclose(pn[:, 0], m.face_normals, atol=1e-12)
    # corners: the angle-weighted normal of a cube corner is the diagonal
    corner = pn[:, 1][np.all(np.abs(m.vertices[m.faces[:, 0]]) == 0.5, axis=1)]
    np.testing.assert_allclose(np.abs(corner), 1 / np.sqrt(3), atol=1e-12)
    ring = edge_neighbours(m.faces)
    assert (ring != np.arange(12)[:, None]).all()  # watertight: a real neighbour each


def test_matches_brute_force_everywhere(lumpy, lumpy_mesh, mesh_distance):
    """Exact within 3 cells of the surface; small errors beyond; signs right."""
    rng = np.random.default_rng(5)
    lo, hi = lumpy_mesh.bounds
    box = rng.uniform(lo - 0.015, hi + 0.015, (600, 3))
    p, n = lumpy.sample_surface(600, rng)
    near = p + n * rng.uniform(-0.003, 0.003, (600, 1))
    q = np.concatenate([box, near])
    ref = mesh_distance(lumpy_mesh, q)
    d = lumpy.sdf(q)
    err = np.abs(d - ref)
    h = lumpy._lazy.sdf.spacing
    close = np.abs(ref) < 3 * h - 1e-4
    assert err[close].max() < 1e-9
    assert err.max() < 0.3e-3 and err.mean() < 0.03e-3
    assert (np.sign(d) == np.sign(ref))[np.abs(ref) > 1e-6].all()


def test_normals_on_surface_and_off(lumpy):
    rng = np.random.default_rng(6)
    p, n = lumpy.sample_surface(3000, rng)
    d, g = lumpy.sdf_and_normals(p)
    assert np.abs(d).max() < 1e-12
    # face normals on faces (a point on an edge may get the edge's pseudonormal)
    assert np.median((g * n).sum(axis=1)) > 1 - 1e-12
    assert np.quantile((g * n).sum(axis=1), 0.99) > 0.99
    # 1 mm out along the normal the gradient points away from the surface
    q = p + 1e-3 * n
    dq, gq = lumpy.sdf_and_normals(q)
    assert np.median(np.abs(dq - 1e-3)) < 1e-6
    np.testing.assert_allclose(np.linalg.norm(gq, axis=1), 1.0)


def test_far_and_outside_grid(lumpy):
    # beyond the grid the exact route answers; a point 1 m away is about 1 m out
    far = np.array([[1.0, 0, 0], [0, -2.0, 0], [0, 0, 0.5]])
    d = lumpy.sdf(far)
    ref = [1.0 - lumpy.bounds[1, 0], 2.0 + lumpy.bounds[0, 1], 0.5 - lumpy.bounds[1, 2]]
    np.testing.assert_allclose(d, ref, atol=2e-3)
    assert np.isnan(lumpy.sdf([[np.nan, 0, 0]])).all()


def test_box_mesh_against_analytic_box():
    box = Box((0.12, 0.08, 0.05))
    shape = MeshShape(box.to_mesh(), resolution=48)
    rng = np.random.default_rng(1)
    q = rng.uniform(-0.08, 0.08, (4000, 3))
    err = np.abs(shape.sdf(q) - box.sdf(q))
    assert err.max() < 1e-3  # a coarse grid, creases of the field inside
    p, _ = box.sample_surface(2000, rng)
    assert np.abs(shape.sdf(p)).max() < 1e-12
    np.testing.assert_allclose(shape.normals_at(p), box.normals_at(p), atol=1e-9)
    # exact mode: no interpolation error anywhere, inside the grid or beyond it
    exact = MeshShape(box.to_mesh(), resolution=48, exact=True)
    np.testing.assert_allclose(exact.sdf(q), box.sdf(q), atol=1e-12)


def test_pose_and_recentring(lumpy_mesh):
    off = lumpy_mesh.copy()
    off.apply_translation([0.2, 0.0, 0.0])  # not centred: the shift goes into the pose
    shape = MeshShape(off, resolution=32)
    np.testing.assert_allclose(shape.pose[:3, 3], off.bounds.mean(axis=0))
    np.testing.assert_allclose(shape.bounds, off.bounds, atol=1e-12)
    np.testing.assert_allclose(shape.to_mesh().vertices, off.vertices, atol=1e-12)
    T = translation([0, 0, 1.0]) @ rotation("y", 90)
    moved = shape.transformed(T)
    assert moved._lazy is shape._lazy  # one build shared by the copies
    p, _ = moved.sample_surface(500, np.random.default_rng(2))
    assert np.abs(moved.sdf(p)).max() < 1e-9


def test_rejects_open_mesh():
    m = trimesh.creation.icosphere(subdivisions=2)
    with pytest.raises(InputError, match="not watertight"):
        MeshShape(trimesh.Trimesh(m.vertices, m.faces[1:]))
    with pytest.raises(InputError, match="Trimesh"):
        MeshShape("cube.stl")
