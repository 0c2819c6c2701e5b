"""`tactilekit complete` and `tactilekit eval-completion` with the baseline completers."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.cloud_io import read_cloud, write_cloud
from tactilekit.data import MeshRecord, write_manifest, write_shard
from tactilekit.testing import sphere_patch_cloud


def run(*args):
    return CliRunner().invoke(build_app(), [str(a) for a in args])


def test_complete_ply_to_ply(tmp_path):
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=400, cap=1.0)
    write_cloud(tmp_path / "in.ply", cloud.points, cloud.normals)
    res = run(
        "complete",
        tmp_path / "in.ply",
        "--out",
        tmp_path / "out.ply",
        "--completer",
        "gpis",
        "--points",
        256,
        "--json",
    )
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["output_points"] == 256
    assert 0 < data["time_s"] < 60  # the completer's own timing, not null
    pred = read_cloud(tmp_path / "out.ply")
    r = np.linalg.norm(pred.points - [0.5, 0.0, 0.03], axis=1)
    assert abs(r.mean() - 0.03) < 3e-3


def test_complete_errors(tmp_path):
    res = run("complete", tmp_path / "missing.ply", "--completer", "gpis")
    assert res.exit_code == 2 and "not found" in res.stderr
    write_cloud(tmp_path / "one.npz", np.array([[0.5, 0, 0.1]]))
    res = run("complete", tmp_path / "one.npz", "--completer", "gpis")
    assert res.exit_code == 2 and "distinct point" in res.stderr
    res = run("complete", tmp_path / "one.npz", "--completer", "gpsi")
    assert res.exit_code == 2 and "Did you mean 'gpis'" in res.stderr


@pytest.fixture
def tiny_dataset(tmp_path):
    rng = np.random.default_rng(1)
    records = []
    for i, r in enumerate([0.03, 0.04]):
        cloud = sphere_patch_cloud(rng, n=300, radius=r, cap=1.0)
        u = rng.normal(size=(512, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        records.append(MeshRecord(cloud, (0.5, 0, 0.03) + r * u, u, "ball", i, np.full(3, 2 * r)))
    write_shard(tmp_path / "test-00000.npz", records)
    write_manifest(
        tmp_path,
        seed=1,
        config={},
        splits={"test": ["test-00000.npz"]},
        counts={"test": 2},
        complete=True,
    )
    return tmp_path


def test_eval_completion_tables(tiny_dataset, tmp_path):
    out = tmp_path / "eval.json"
    res = run(
        "eval-completion",
        tiny_dataset,
        "-c",
        "gpis",
        "-c",
        "superquadric",
        "--limit",
        4,
        "--points",
        256,
        "--out",
        out,
        "--json",
    )
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    for name in ("gpis", "superquadric"):
        table = data["results"][name]["by_category"]
        assert table["all"]["n"] == 4 and table["ball"]["chamfer_mm"] < 5.0
    saved = json.loads(out.read_text())
    assert len(saved["results"]["gpis"]["rows"]) == 4


def test_eval_completion_bad_dataset(tmp_path):
    res = run("eval-completion", tmp_path, "-c", "gpis")
    assert res.exit_code == 2 and "not a tactilekit dataset" in res.stderr


def test_limited_evaluation_covers_every_level(tiny_dataset):
    from tactilekit.data import TactileDataset
    from tactilekit.evaluation import evaluate_completer
    from tactilekit.plugins import create

    rows = evaluate_completer(
        create("completer", "superquadric"),
        TactileDataset(tiny_dataset, "test"),
        n_points=128,
        rng=np.random.default_rng(0),
        limit=10,
    )
    assert sorted({r["truncation"] for r in rows}) == [round(0.1 * i, 1) for i in range(10)]
    assert {r["record"] for r in rows} == {0, 1}
    assert "contact_mesh_mm" not in rows[0]


def test_evaluation_measures_the_contacts_distance_to_the_belief_mesh(tiny_dataset):
    from tactilekit.data import TactileDataset
    from tactilekit.evaluation import evaluate_completer
    from tactilekit.plugins import create

    ds = TactileDataset(tiny_dataset, "test")
    kw = dict(n_points=512, rng=np.random.default_rng(0), limit=4, contacts_to_mesh=True)
    fit = evaluate_completer(create("completer", "superquadric"), ds, **kw)
    # A fit through the contacts' sphere passes within a millimetre of them; a mesh of
    # the same points moved 5 mm outward is 5 mm off.
    assert all(0.0 <= r["contact_mesh_mm"] < 1.0 for r in fit)

    class Outward(type(create("completer", "superquadric"))):
        def _predict(self, cloud, n_points, n_samples, rng):
            belief = super()._predict(cloud, n_points, n_samples, rng)
            centre = np.asarray(belief.info["centre_m"])
            out = belief.points - centre
            belief.points = centre + out * (1 + 0.005 / np.linalg.norm(out, axis=1))[:, None]
            return belief

    off = evaluate_completer(Outward(), ds, **kw)
    assert all(4.0 < r["contact_mesh_mm"] < 6.0 for r in off)


def test_piling_says_how_much_more_densely_a_belief_covers_the_measured_patches():
    from tactilekit.evaluation import piling

    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(4000, 3))
    sphere = 0.05 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)
    contacts = sphere[sphere[:, 2] > 0.045]  # a measured cap
    even = sphere[rng.permutation(4000)[:2000]]
    assert piling(even, sphere, contacts) == pytest.approx(1.0, abs=0.15)
    piled = even.copy()  # a quarter of the points moved onto the cap
    piled[:500] = contacts[rng.integers(len(contacts), size=500)]
    assert piling(piled, sphere, contacts) > 3.0
    assert np.isnan(piling(even, sphere, contacts + 1.0))  # no true point near them
