import numpy as np
import pytest

from tactilekit.cloud_io import read_cloud, write_cloud
from tactilekit.errors import InputError


@pytest.mark.parametrize("suffix", [".ply", ".npz"])
def test_round_trip_with_normals(tmp_path, suffix):
    rng = np.random.default_rng(0)
    pts, nrm = rng.random((50, 3)), rng.normal(size=(50, 3))
    write_cloud(tmp_path / f"c{suffix}", pts, nrm)
    cloud = read_cloud(tmp_path / f"c{suffix}")
    np.testing.assert_allclose(cloud.points, pts, atol=1e-6)
    np.testing.assert_allclose(cloud.normals, nrm, atol=1e-6)


def test_ascii_ply_without_normals(tmp_path):
    p = tmp_path / "a.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n0 0 0\n1 2 3\n"
    )
    cloud = read_cloud(p)
    np.testing.assert_allclose(cloud.points, [[0, 0, 0], [1, 2, 3]])
    assert not cloud.normals.any()


def test_trimesh_reads_what_we_write(tmp_path):
    import trimesh

    write_cloud(tmp_path / "c.ply", np.eye(3))
    np.testing.assert_allclose(trimesh.load(tmp_path / "c.ply").vertices, np.eye(3))


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_cloud(tmp_path / "none.ply")
    (tmp_path / "x.ply").write_bytes(b"garbage")
    with pytest.raises(InputError, match="not a PLY"):
        read_cloud(tmp_path / "x.ply")
    write_cloud(tmp_path / "t.ply", np.ones((100, 3)))
    data = (tmp_path / "t.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-50])
    with pytest.raises(InputError, match="truncated"):
        read_cloud(tmp_path / "t.ply")
    (tmp_path / "c.xyz").write_text("1 2 3")
    with pytest.raises(InputError, match="unsupported"):
        read_cloud(tmp_path / "c.xyz")
    np.savez(tmp_path / "n.npz", pts=np.ones((3, 3)))
    with pytest.raises(InputError, match="'points'"):
        read_cloud(tmp_path / "n.npz")
