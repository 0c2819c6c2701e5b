"""`touch --out` writes contacts.ply; `complete --mesh` writes a watertight mesh."""

import json

import numpy as np
import trimesh
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.cloud_io import read_cloud, write_cloud
from tactilekit.testing import sphere_patch_cloud


def run(*args):
    return CliRunner().invoke(build_app(), [str(a) for a in args])


def test_complete_writes_mesh_beside_points(tmp_path):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=300, cap=1.0)
    write_cloud(tmp_path / "in.ply", cloud.points, cloud.normals)
    for suffix in (".ply", ".obj"):
        mesh_path = tmp_path / f"mesh{suffix}"
        res = run(
            "complete", tmp_path / "in.ply", "--out", tmp_path / "out.ply",
            "--completer", "superquadric", "--points", 512, "--mesh", mesh_path, "--json",
        )  # fmt: skip
        assert res.exit_code == 0, res.stderr
        data = json.loads(res.stdout)
        assert data["mesh"] == str(mesh_path)
        mesh = trimesh.load(mesh_path, force="mesh")
        assert mesh.is_watertight and mesh.volume > 0
        assert len(mesh.faces) == data["mesh_faces"]
        pred = read_cloud(tmp_path / "out.ply")
        _, dist, _ = trimesh.proximity.closest_point(mesh, pred.points)
        assert dist.mean() < 1e-3


def test_complete_mesh_bad_suffix_refused_before_work(tmp_path):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=100, cap=1.0)
    write_cloud(tmp_path / "in.ply", cloud.points, cloud.normals)
    res = run(
        "complete", tmp_path / "in.ply", "--out", tmp_path / "out.ply",
        "--completer", "superquadric", "--mesh", tmp_path / "mesh.stl",
    )  # fmt: skip
    assert res.exit_code == 2
    assert "unsupported mesh format" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out.ply").exists()


def test_touch_writes_contacts_ply_that_complete_reads(tmp_path):
    res = run("touch", "--object", "ball-small", "--out", tmp_path, "--json")
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    ply = tmp_path / "contacts.ply"
    assert data["contacts_file"] == str(ply)
    v = trimesh.load(ply, process=False).metadata["_ply_raw"]["vertex"]["data"]
    assert {"x", "nx", "interaction", "time"} <= set(v.dtype.names)
    cloud = read_cloud(ply)
    assert len(cloud) == len(v) == data["contacts"] > 0
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-3)


def test_touch_without_contact_leaves_no_stale_contacts(tmp_path):
    (tmp_path / "contacts.ply").write_bytes(b"an earlier touch's contacts")
    res = run("touch", "--direction", "0,0,-1", "--out", tmp_path)  # from under the post
    assert res.exit_code == 1
    assert not (tmp_path / "contacts.ply").exists()
