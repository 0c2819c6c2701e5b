"""Bad mesh files are named for what is wrong with them."""

from __future__ import annotations

import os

import pytest

from tactilekit.errors import InputError
from tactilekit.geometry.meshes import load_mesh

TETRA_WITH_NAN = """v 0 0 0
v 0.1 0 0
v 0 0.1 0
v nan 0 0.1
f 1 2 3
f 1 2 4
f 2 3 4
f 1 3 4
"""


def test_nan_vertices_are_reported_as_nan_not_as_holes(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text(TETRA_WITH_NAN)
    with pytest.raises(InputError, match="1 vertices with NaN"):
        load_mesh(path)


def test_a_finite_tetrahedron_still_loads(tmp_path):
    path = tmp_path / "ok.obj"
    path.write_text(TETRA_WITH_NAN.replace("nan", "0"))
    mesh = load_mesh(path)
    assert mesh.is_watertight and len(mesh.faces) == 4


@pytest.mark.parametrize("kind", ["dir", "fifo", "device"])
def test_not_a_regular_file(tmp_path, kind):
    if kind == "dir":
        path = tmp_path / "mesh.obj"
        path.mkdir()
    elif kind == "fifo":
        path = tmp_path / "mesh.obj"
        os.mkfifo(path)
    else:
        path = "/dev/zero"
    with pytest.raises(InputError, match="not a regular file"):
        load_mesh(path)
