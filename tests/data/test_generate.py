"""Dataset generation: the paper's heuristic, shards, manifest, resume, reproducibility."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.data import TactileDataset, read_manifest
from tactilekit.data.generate import GenerateConfig, generate
from tactilekit.errors import InputError

TINY = dict(
    counts={"train": 2, "val": 0, "test": 1},
    interactions=2,
    meshes_per_shard=1,
    categories=("ball",),
    gt_points=256,
)


def test_records_hold_ordered_contacts_and_ground_truth(tmp_path):
    # exact sensing: the contacts are the taxels on the surface (the realistic model's
    # noise and pose error are checked below)
    counts = generate(tmp_path, GenerateConfig(**TINY, sensor="ideal"), seed=3)
    assert counts["complete"] and counts["meshes"] == {"train": 2, "val": 0, "test": 1}
    ds = TactileDataset(tmp_path, "train")
    assert len(ds) == 2 * 10  # ten truncation levels per record
    for rec in ds.records:
        assert len(rec.cloud) > 0
        assert rec.gt_points.shape == (256, 3)
        assert set(np.unique(rec.cloud.interaction)) <= {0, 1}
        assert np.all(np.diff(rec.cloud.interaction) >= 0)  # chronological
        # Contacts lie on the true surface (within the 1 mm skin and taxel spacing).
        from scipy.spatial import cKDTree

        d, _ = cKDTree(rec.gt_points).query(rec.cloud.points)
        assert np.median(d) < 4e-3
    cloud, rec, level = ds.sample(9)
    assert level == pytest.approx(0.9) and len(cloud) < len(rec.cloud)


def test_realistic_sensing_is_recorded_and_stays_near_the_surface(tmp_path):
    from tactilekit.sensor_model import PRESETS

    generate(tmp_path, GenerateConfig(**TINY, sensor="realistic"), seed=3)
    assert read_manifest(tmp_path)["config"]["sensor"] == PRESETS["realistic"].as_dict()
    from scipy.spatial import cKDTree

    for rec in TactileDataset(tmp_path, "train").records:
        d, _ = cKDTree(rec.gt_points).query(rec.cloud.points)
        assert np.median(d) < 6e-3  # noise 0.5 mm, pose error 1 mm, on 256 samples
    with pytest.raises(InputError, match="another seed or config"):
        generate(tmp_path, GenerateConfig(**TINY, sensor="ideal"), seed=3)


def test_same_seed_same_data_and_rerun_is_a_no_op(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    generate(a, GenerateConfig(**TINY), seed=5)
    generate(b, GenerateConfig(**TINY), seed=5)
    ra, rb = TactileDataset(a, "test").records, TactileDataset(b, "test").records
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x.cloud.points, y.cloud.points)
    mtime = {p.name: p.stat().st_mtime_ns for p in a.glob("*.npz")}
    generate(a, GenerateConfig(**TINY), seed=5)
    assert {p.name: p.stat().st_mtime_ns for p in a.glob("*.npz")} == mtime


def test_interrupted_run_resumes_missing_shards(tmp_path, monkeypatch):
    import tactilekit.data.generate as gen

    real = gen.generate_shard
    calls = []

    def flaky(cfg, seed, shard, root):
        calls.append(shard[1])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(cfg, seed, shard, root)

    monkeypatch.setattr(gen, "generate_shard", flaky)
    with pytest.raises(KeyboardInterrupt):
        generate(tmp_path, GenerateConfig(**TINY), seed=1)
    m = read_manifest(tmp_path)
    assert not m["complete"] and len(m["counts"]["shards"]) == 2
    monkeypatch.setattr(gen, "generate_shard", real)
    counts = generate(tmp_path, GenerateConfig(**TINY), seed=1)
    assert counts["complete"] and counts["shards"] == 3


def test_other_seed_in_same_directory_is_refused(tmp_path):
    generate(tmp_path, GenerateConfig(**TINY), seed=1)
    with pytest.raises(InputError, match="another seed or config"):
        generate(tmp_path, GenerateConfig(**TINY), seed=2)


def test_cli_generate_and_errors(tmp_path):
    runner = CliRunner()
    args = [
        "generate",
        "--out",
        str(tmp_path / "d"),
        "--train",
        "1",
        "--val",
        "0",
        "--test",
        "0",
        "--interactions",
        "2",
        "--categories",
        "ball",
        "-j",
        "1",
        "--json",
    ]
    res = runner.invoke(build_app(), args)
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["meshes"]["train"] == 1
    res = runner.invoke(
        build_app(), [*args[:-1], "--modes", "rolling", "--gripper", "parallel-jaw"]
    )
    assert res.exit_code == 2 and "needs a gripper with palm" in res.stderr
    res = runner.invoke(build_app(), [*args[:-1], "--categories", "torus"])
    assert res.exit_code == 2 and "unknown category 'torus'" in res.stderr
