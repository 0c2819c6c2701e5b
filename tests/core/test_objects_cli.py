"""`tactilekit objects list` and `objects show`: the catalogue and user meshes."""

import json

import numpy as np
import trimesh
from typer.testing import CliRunner

from tactilekit.cli import build_app


def run(*args):
    return CliRunner().invoke(build_app(), [str(a) for a in args])


def test_list_has_the_nine_paper_objects():
    res = run("objects", "list", "--json")
    assert res.exit_code == 0
    objs = {o["name"]: o for o in json.loads(res.stdout)["objects"]}
    assert len(objs) == 9
    assert objs["ball-small"]["dimensions_mm"] == {"rx": 30.0, "ry": 30.0, "rz": 30.0}
    assert objs["cylinder-dr"]["dimensions_mm"]["rx"] == 25.0
    table = run("objects", "list").stdout
    assert "box-big" in table and "cylinder-small" in table


def test_show_writes_a_picture(tmp_path):
    out = tmp_path / "ball.png"
    res = run("objects", "show", "ball-small", "--out", out, "--json")
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["extent_mm"] == [60.0, 60.0, 60.0]
    assert out.stat().st_size > 10_000


def test_show_a_mesh_in_mm(tmp_path):
    mesh = trimesh.creation.box(extents=(80, 40, 20))
    path = tmp_path / "part.stl"
    mesh.export(path)
    res = run("objects", "show", path, "--units", "mm", "--out", tmp_path / "p.png", "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["extent_mm"] == [80.0, 40.0, 20.0]
    res = run("objects", "show", path, "--out", tmp_path / "p.png")  # 80 m: wrong units
    assert res.exit_code == 2 and "--units mm" in res.stderr


def test_show_errors(tmp_path):
    res = run("objects", "show", "bal-small", "--out", tmp_path / "x.png")
    assert res.exit_code == 2 and "Did you mean 'ball-small'" in res.stderr
    assert res.stderr.count("\n") == 1
    holey = trimesh.creation.icosphere(radius=0.03)
    holey.update_faces(np.arange(len(holey.faces)) >= 40)  # a hole of 40 faces
    holey.export(tmp_path / "holey.stl")
    res = run("objects", "show", tmp_path / "holey.stl", "--out", tmp_path / "h.png")
    # Either repaired (a picture) or refused in one line; never a traceback.
    assert res.exit_code in (0, 2) and "Traceback" not in res.stderr
    if res.exit_code == 2:
        assert "watertight" in res.stderr or "hole" in res.stderr
    (tmp_path / "junk.obj").write_text("this is not a mesh")
    res = run("objects", "show", tmp_path / "junk.obj", "--out", tmp_path / "j.png")
    assert res.exit_code == 2 and "Traceback" not in res.stderr
