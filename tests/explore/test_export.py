"""Episode and belief export: clouds with fields, a watertight mesh, files written as it runs."""

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactilekit.cloud_io import read_cloud
from tactilekit.errors import InputError
from tactilekit.explore.episode import ExploreConfig
from tactilekit.explore.run import EpisodeSpec, run_episode
from tactilekit.export import belief_mesh, not_stray, write_contacts, write_mesh
from tactilekit.types import TactileCloud


def _sphere(n: int, seed: int = 0) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _vertex_fields(path) -> dict:
    v = trimesh.load(path, process=False).metadata["_ply_raw"]["vertex"]["data"]
    return {name: v[name] for name in v.dtype.names}


def test_sphere_mesh_is_watertight_outward_and_close():
    r, centre = 0.04, np.array([0.1, -0.05, 0.2])
    u = _sphere(2048)
    pts = centre + r * u
    for normals in (u, None):  # the completer's normals, or estimated ones
        t = time.perf_counter()
        mesh = belief_mesh(pts, normals)
        took = time.perf_counter() - t
        assert mesh.is_watertight
        assert mesh.volume == pytest.approx(4 / 3 * np.pi * r**3, rel=0.03)  # > 0: outward
        _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
        assert dist.mean() < 1e-3
        assert took < 5.0  # about 0.5 s alone; generous for a loaded test machine


def test_flat_faces_on_grid_planes_still_close():
    # a cube whose faces fall exactly on grid nodes: zero-area triangles must not open it
    rng = np.random.default_rng(1)
    c = rng.uniform(-1, 1, size=(3000, 3))
    ax = np.abs(c).argmax(1)
    c[np.arange(len(c)), ax] = np.sign(c[np.arange(len(c)), ax])
    mesh = belief_mesh(0.03 * c)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(0.06**3, rel=0.05)


def test_a_box_mesh_keeps_its_edges():
    # The tangent planes are weighted over the points' spacing: twice that rounded the
    # edges (0.19 mm mean from the true surface here, against 0.13) and, on generated
    # beliefs, pulled the mesh 12-14 % farther from the true surface (docs/outputs.md).
    box = trimesh.creation.box((0.08, 0.06, 0.04))
    pts, _ = trimesh.sample.sample_surface(box, 2048, seed=1)
    mesh = belief_mesh(pts)
    truth, _ = trimesh.sample.sample_surface(box, 2000, seed=2)
    _, dist, _ = trimesh.proximity.closest_point(mesh, truth)
    assert dist.mean() < 0.16e-3
    assert mesh.volume == pytest.approx(box.volume, rel=0.015)


def test_points_scattered_off_the_surface_raise_no_spikes():
    # A one-step diffusion sample scatters a few per cent of its points off its surface
    # layer; meshed, each stray drew a spike or a tube (docs/completion.md, session 13).
    r = 0.03
    u = _sphere(2000)
    rng = np.random.default_rng(3)
    strays = _sphere(48, seed=1) * rng.uniform(1.1, 1.3, (48, 1)) * r
    pts = np.vstack([r * u, strays])
    keep = not_stray(pts)
    assert keep[:2000].mean() > 0.99  # the surface's own points are kept
    assert (~keep[2000:]).mean() > 0.9
    mesh = belief_mesh(pts)
    radius = np.linalg.norm(mesh.vertices, axis=1)
    assert mesh.is_watertight and radius.max() < 1.1 * r  # 1.46 r with the strays kept


def test_mesh_refuses_too_few_points():
    with pytest.raises(InputError, match="at least 4"):
        belief_mesh(np.zeros((2, 3)))


def test_mesh_files_load_back(tmp_path):
    mesh = belief_mesh(0.03 * _sphere(500))
    for suffix in (".ply", ".obj"):
        write_mesh(tmp_path / f"m{suffix}", mesh)
        back = trimesh.load(tmp_path / f"m{suffix}", force="mesh")
        assert len(back.faces) == len(mesh.faces) and back.is_watertight
    with pytest.raises(InputError, match="unsupported mesh format"):
        write_mesh(tmp_path / "m.stl", mesh)


def test_contacts_ply_keeps_normals_touch_index_and_time(tmp_path):
    pts = np.random.default_rng(2).uniform(-0.02, 0.02, (7, 3))
    nrm = np.tile([0.0, 0.0, 1.0], (7, 1))
    cloud = TactileCloud(
        pts, nrm, np.zeros(7), np.zeros(7, np.int32), np.zeros(7, np.int32),
        np.array([0, 0, 1, 1, 1, 2, 2], np.int32), np.linspace(0, 1, 7),
    )  # fmt: skip
    write_contacts(tmp_path / "c.ply", cloud)
    f = _vertex_fields(tmp_path / "c.ply")
    assert f["interaction"].dtype.kind == "i"
    np.testing.assert_array_equal(f["interaction"], cloud.interaction)
    np.testing.assert_allclose(f["time"], cloud.time)
    back = read_cloud(tmp_path / "c.ply")  # the completer's reader takes it as input
    np.testing.assert_allclose(back.points, pts, atol=1e-6)
    np.testing.assert_allclose(back.normals, nrm)


def test_floating_episode_writes_every_export(tmp_path):
    rows = []
    (tmp_path / "stale.ply").write_text("left by an earlier run")
    res, summary = run_episode(
        EpisodeSpec(object="ball-small", mode="grazing", completer="superquadric", seed=1),
        ExploreConfig(max_interactions=2, arm=False, n_points=512, max_plans=4),
        out=tmp_path,
        on_interaction=rows.append,
    )
    assert len(rows) == res.n_interactions  # the caller's callback still runs
    # The summary names what this episode wrote, nothing else in the folder.
    assert sorted(Path(f).name for f in summary["exports"]) == sorted(
        ["contacts.ply", "beliefs.ply", "belief.ply", "belief_mesh.ply", "belief_mesh.obj"]
    )
    contacts = _vertex_fields(tmp_path / "contacts.ply")
    assert len(contacts["x"]) == len(res.cloud)
    assert {"nx", "ny", "nz", "interaction", "time"} <= set(contacts)
    np.testing.assert_array_equal(contacts["interaction"], res.cloud.interaction)
    beliefs = _vertex_fields(tmp_path / "beliefs.ply")
    done = [r["interaction"] for r in res.interactions if "completion_error" not in r]
    assert sorted(set(beliefs["interaction"].tolist())) == done
    final = read_cloud(tmp_path / "belief.ply")
    np.testing.assert_allclose(final.points, res.belief.points, atol=1e-6)
    assert np.allclose(np.linalg.norm(final.normals, axis=1), 1.0, atol=1e-3)
    for suffix in (".ply", ".obj"):
        mesh = trimesh.load(tmp_path / f"belief_mesh{suffix}", force="mesh")
        assert mesh.is_watertight and mesh.volume > 0
        _, dist, _ = trimesh.proximity.closest_point(mesh, res.belief.points)
        assert dist.mean() < 1e-3
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_interrupted_episode_keeps_the_files_of_touches_done(tmp_path):
    def stop_after_first(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_episode(
            EpisodeSpec(object="ball-small", mode="grazing", completer="superquadric", seed=1),
            ExploreConfig(max_interactions=3, arm=False, n_points=512, max_plans=4),
            out=tmp_path,
            on_interaction=stop_after_first,
        )
    contacts = _vertex_fields(tmp_path / "contacts.ply")
    assert set(contacts["interaction"].tolist()) == {0}
    assert (tmp_path / "belief.ply").is_file()
    assert trimesh.load(tmp_path / "belief_mesh.ply", force="mesh").is_watertight


def test_open_belief_gets_a_thin_shell_not_the_grid_walls():
    u = _sphere(1500)
    down = u[:, 2] < 0
    bowl = 0.03 * u[down]  # a hemisphere: no volume of its own
    mesh = belief_mesh(bowl, u[down])
    assert mesh.is_watertight and mesh.volume > 0
    # around the bowl, not closed by the grid's skin far from it
    assert np.all(mesh.bounds[1] - mesh.bounds[0] < 0.066)
    assert mesh.bounds[1][2] < 0.005
    _, dist, _ = trimesh.proximity.closest_point(mesh, bowl)
    assert dist.mean() < 1e-3


def test_belief_mesh_stays_watertight_through_a_ply_file(tmp_path):
    """A superquadric belief whose marching-cubes surface had two vertices closer than
    float32 resolves: PLY stores float32, and reading it back merged them into a pinch
    (not watertight) until the near-surface nudge kept them apart."""
    data = np.load(Path(__file__).parent / "data" / "pinch_belief.npz")
    mesh = belief_mesh(data["points"], data["normals"])
    assert mesh.is_watertight
    for suffix in (".ply", ".obj"):
        write_mesh(tmp_path / f"m{suffix}", mesh)
        back = trimesh.load(tmp_path / f"m{suffix}", force="mesh")
        assert back.is_watertight and len(back.vertices) == len(mesh.vertices)
