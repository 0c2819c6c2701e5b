"""load_mesh: formats, units, repair and every refusal."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tactilekit.errors import InputError
from tactilekit.geometry import load_mesh


@pytest.fixture()
def box():
    return trimesh.creation.box((0.05, 0.06, 0.07))


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".glb"])
def test_formats_load_centred_and_watertight(tmp_path, box, suffix):
    path = tmp_path / f"box{suffix}"
    box.copy().apply_translation([0.3, 0.1, 0.0]).export(path)
    mesh = load_mesh(path)
    assert mesh.is_watertight and mesh.volume > 0
    np.testing.assert_allclose(mesh.extents, [0.05, 0.06, 0.07], atol=1e-7)
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-12)
    assert mesh.metadata["name"] == "box"


def test_scene_parts_are_concatenated_with_transforms(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box((0.05, 0.05, 0.05)))
    scene.add_geometry(
        trimesh.creation.box((0.02, 0.02, 0.02)),
        transform=trimesh.transformations.translation_matrix([0.1, 0, 0]),
    )
    path = tmp_path / "two.glb"
    scene.export(path)
    mesh = load_mesh(path)
    assert len(mesh.faces) == 24
    np.testing.assert_allclose(mesh.extents, [0.135, 0.05, 0.05], atol=1e-6)


def test_millimetres(tmp_path, box):
    path = tmp_path / "mm.stl"
    box.copy().apply_scale(1000).export(path)
    np.testing.assert_allclose(load_mesh(path, units="mm").extents, [0.05, 0.06, 0.07])
    with pytest.raises(InputError, match="units must be one of"):
        load_mesh(path, units="inch")


def test_small_hole_is_repaired(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    path = tmp_path / "one_face_missing.stl"
    trimesh.Trimesh(sphere.vertices, sphere.faces[1:]).export(path)
    mesh = load_mesh(path)
    assert mesh.is_watertight and len(mesh.faces) == len(sphere.faces)


def test_reversed_winding_is_fixed(tmp_path, box):
    path = tmp_path / "inside_out.ply"
    inv = box.copy()
    inv.invert()
    inv.export(path)
    assert load_mesh(path).volume > 0


def test_big_hole_is_refused_with_counts(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    keep = ~np.isin(sphere.faces, [0]).any(axis=1)  # the fan around one vertex: 5 edges
    keep &= ~np.isin(sphere.faces, [20]).any(axis=1)
    path = tmp_path / "holes.stl"
    trimesh.Trimesh(sphere.vertices, sphere.faces[keep]).export(path)
    pattern = r"not watertight after repair \(\d+ open edges around 2 hole"
    with pytest.raises(InputError, match=pattern):
        load_mesh(path)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="mesh file not found"):
        load_mesh(tmp_path / "nope.stl")
    with pytest.raises(InputError, match="directory"):
        load_mesh(tmp_path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        load_mesh(path)


@pytest.mark.parametrize(
    ("name", "data"),
    [
        ("garbage.stl", b"\x00\x01 this is not a mesh" * 10),
        ("garbage.obj", b"hello world\nfoo bar\n"),
        ("garbage.ply", b"ply\nformat nonsense\n"),
        ("garbage.glb", b"glTF not really"),
    ],
)
def test_garbage_file(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(InputError) as e:
        load_mesh(path)
    msg = str(e.value)
    assert "\n" not in msg and name in msg
    assert "could not read" in msg or "no triangles" in msg or "no faces" in msg


def test_point_cloud_has_no_faces(tmp_path):
    path = tmp_path / "points.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(path)
    with pytest.raises(InputError, match="no faces"):
        load_mesh(path)


def test_unsupported_suffix(tmp_path):
    path = tmp_path / "cloud.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(InputError, match=r"unsupported mesh format '.xyz'.*\.stl"):
        load_mesh(path)


def test_absurd_scale_suggests_units(tmp_path, box):
    path = tmp_path / "building.stl"
    box.copy().apply_scale(2000).export(path)  # 140 m
    with pytest.raises(InputError, match=r"is 140 m across.*--units mm"):
        load_mesh(path)
    tiny = tmp_path / "tiny.stl"
    box.copy().apply_scale(0.01).export(tiny)  # 0.7 mm
    with pytest.raises(InputError, match=r"0.7 mm across, smaller than 5 mm"):
        load_mesh(tiny)
