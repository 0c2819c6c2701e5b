"""The catalogue of bad inputs (issue 11), one row a case: what the user sees, exit code.

Every row runs the command in-process (``tactilekit.cli.main``) and must be answered
before any simulation, model or trial runs, so each takes well under a second. The
table is the one in docs/reliability.md; a row's id is its test name there.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from tactilekit_plugins.completers.spvd.completer import DEFAULT_CHECKPOINT

from tactilekit.cli import main
from tactilekit.cloud_io import write_cloud
from tactilekit.testing import sphere_patch_cloud

FUZZ = Path(__file__).resolve().parents[1] / "data" / "fuzz"
SPVD_DEFAULT = DEFAULT_CHECKPOINT  # superquadric-seeded: no teacher for distillation


class Files:
    """Inputs a case needs, made on demand in the test's folder."""

    def __init__(self, root: Path):
        self.root = root

    def cloud(self, name: str = "in.ply") -> str:
        c = sphere_patch_cloud(np.random.default_rng(0), n=200, cap=1.0)
        write_cloud(self.root / name, c.points, c.normals)
        return str(self.root / name)

    def text(self, name: str, text: str) -> str:
        (self.root / name).write_text(text)
        return str(self.root / name)

    def config(self, options: dict) -> str:
        return self.text("bench.json", json.dumps(options))

    def fifo(self) -> str:
        os.mkfifo(self.root / "fifo")
        return str(self.root / "fifo")

    def out(self, name: str) -> str:
        return str(self.root / "out" / name)

    def results(self) -> str:
        return self.out("r.jsonl")


@dataclass
class Case:
    id: str
    argv: Callable[[Files], list[str]]
    code: int
    needle: str  # must be in the error line (or stdout for a successful run)


BENCH = ["benchmark", "--objects", "ball-small", "--modes", "grasp"]

CASES = [
    # Tracebacks and lost text: messages are plain text, never markup
    Case("complete_markup_name", lambda f: ["complete", "a[/]b.ply"], 2, "a[/]b.ply"),
    Case("objects_show_markup_name", lambda f: ["objects", "show", "[/bold]"], 2, ": [/bold]"),
    # Vague or wrong: usage errors are one error: line
    Case("usage_points_below_range", lambda f: ["complete", f.cloud(), "--points", "10"], 2,
         "'--points'"),
    Case("usage_seed_not_a_number", lambda f: ["explore", "--seed", "abc"], 2, "'--seed'"),
    Case("usage_workers_negative", lambda f: [*BENCH, "-j", "-1"], 2, "'--workers'"),
    Case("usage_unknown_option", lambda f: ["touch", "--no-such"], 2, "--no-such"),
    # Exit 1 with a leaked exception, now exit 2 with a plain message
    *(
        Case(id, lambda f, name=name: ["complete", str(FUZZ / name)], 2, needle)
        for id, name, needle in (
            ("ply_count_lots", "ply_count_not_a_number.ply",
             "vertex count must be a whole number, got 'lots'"),
            ("ply_count_negative", "ply_count_negative.ply", "must be 0 or more, got -5"),
            ("ply_count_zero", "ply_count_zero.ply", "declares 0 vertices"),
            ("ply_short_row", "ply_short_row.ply", "columns changed from 3 to 2"),
            ("ply_text_body", "ply_text_body.ply", "could not convert string 'hello'"),
            ("npz_string_points", "npz_string_points.npz", "array of numbers"),
        )
    ),
    Case("seed_negative", lambda f: ["complete", f.cloud(), "--seed", "-1"], 2, "'--seed'"),
    Case("config_wrong_type", lambda f: [*BENCH, "--config", f.config({"seed": "1"}),
                                         "--results", f.results()], 2, "seed must be an integer"),
    Case("eval_limit_zero", lambda f: ["eval-completion", str(f.root), "--limit", "0"], 2,
         "'--limit'"),
    Case("complete_out_uncreatable",
         lambda f: ["complete", f.cloud(), "--out", f.text("file", "") + "/o.ply"], 2,
         "exists and is not a directory"),
    Case("benchmark_results_uncreatable",
         lambda f: [*BENCH, "--results", f.text("file", "") + "/r.jsonl"], 2,
         "exists and is not a directory"),
    Case("explore_out_is_a_file", lambda f: ["explore", "--out", f.text("file", "")], 2,
         "exists and is not a directory"),
    # Exit 0 for bad values, now exit 2 before any work
    Case("explore_trial_7", lambda f: ["explore", "--trial", "7"], 2, "'--trial'"),
    Case("benchmark_trials_7", lambda f: [*BENCH, "--trials", "7"], 2,
         "--trials must be in 0..4, got 7"),
    Case("benchmark_trials_negative", lambda f: [*BENCH, "--trials", "-1"], 2,
         "--trials must be in 0..4, got -1"),
    Case("benchmark_trials_comma", lambda f: [*BENCH, "--trials", ","], 2,
         "--trials names nothing"),
    Case("benchmark_objects_empty", lambda f: ["benchmark", "--objects", ""], 2,
         "--objects names nothing"),
    Case("generate_train_negative", lambda f: ["generate", "--train", "-1"], 2, "'--train'"),
    Case("generate_workers_negative", lambda f: ["generate", "-j", "-3"], 2, "'--workers'"),
    Case("generate_nothing", lambda f: ["generate", "--train", "0", "--val", "0", "--test", "0"],
         2, "nothing to generate"),
    Case("train_prior_unknown",
         lambda f: ["train", "--data", "synthetic", "--prior", "foo", "--out", f.out("spvd")],
         2, "--prior: unknown completer 'foo'"),
    Case("train_distill_missing",
         lambda f: ["train", "--data", "synthetic", "--distill", f.out("no.safetensors")],
         2, "--distill checkpoint"),
    Case("train_distill_prior_teacher",
         lambda f: ["train", "--data", "synthetic", "--steps", "1", "--out", f.out("d"),
                    "--distill", str(SPVD_DEFAULT)],
         2, "samples from the prior 'superquadric'"),
    Case("train_tune_without_init",
         lambda f: ["train", "--data", "synthetic", "--tune-sampler", "--out", f.out("t")],
         2, "--tune-sampler tunes a checkpoint's sampler: give --init"),
    Case("train_tune_prior_checkpoint",
         lambda f: ["train", "--data", "synthetic", "--steps", "1", "--out", f.out("t2"),
                    "--tune-sampler", "--init", str(SPVD_DEFAULT)],
         2, "samples from the prior 'superquadric'; tune a noise-start checkpoint"),
    Case("train_transport_without_tune",
         lambda f: ["train", "--data", "synthetic", "--transport-weight", "1",
                    "--out", f.out("t3")],
         2, "--transport-weight applies only to --tune-sampler's loss: add it"),
    Case("touch_standoff_negative", lambda f: ["touch", "--standoff-mm", "-50"], 2,
         "--standoff-mm must be above 0"),
    Case("touch_direction_zero", lambda f: ["touch", "--direction", "0,0,0"], 2,
         "non-zero finite"),
    Case("config_unknown_key", lambda f: [*BENCH, "--config", f.config({"max_interaction": 5})],
         2, "unknown option(s) max_interaction"),
    Case("config_arm_string", lambda f: [*BENCH, "--config", f.config({"arm": "false"})], 2,
         'arm must be true or false, got "false"'),
    Case("config_episode_unknown", lambda f: [*BENCH, "--config", f.config({"episode": {"x": 1}})],
         2, "unknown episode setting(s) x"),
    # Misleading, now saying what is wrong
    Case("complete_directory", lambda f: ["complete", str(f.root)], 2, "is a directory"),
    Case("objects_show_directory", lambda f: ["objects", "show", str(f.root)], 2,
         "is a directory"),
    Case("mesh_nan_vertices", lambda f: ["objects", "show", str(FUZZ / "obj_nan_vertex.obj"),
                                         "--out", f.out("o.png")], 2, "NaN"),
    Case("explore_url", lambda f: ["explore", "--object", "https://example.org/mug.stl"], 2,
         "URLs are not fetched; download the file first: https://example.org/mug.stl"),
    Case("benchmark_url", lambda f: ["benchmark", "--objects", "https://example.org/m.stl"], 2,
         "https://example.org/m.stl"),
    Case("complete_url", lambda f: ["complete", "https://example.org/c.ply"], 2,
         "URLs are not fetched; download the file first: https://example.org/c.ply"),
    Case("config_url", lambda f: [*BENCH, "--config", "http://example.org/b.json"], 2,
         "URLs are not fetched; download the file first: http://example.org/b.json"),
    Case("npz_garbage_not_pickled", lambda f: ["complete", str(FUZZ / "npz_random_bytes.npz")], 2,
         "is not an NPZ file"),
    Case("benchmark_gripper_mode_mismatch_quiet",
         lambda f: [*BENCH[:3], "--modes", "rolling", "--gripper", "parallel-jaw", "-q",
                    "--results", f.results()], 2, "'palm-rolling' needs a gripper with palm"),
    Case("complete_out_is_input", lambda f: ["complete", f.cloud(), "--out", f.cloud()], 2,
         "is also an input"),
    Case("complete_count_exceeds_body",
         lambda f: ["complete", str(FUZZ / "ply_count_exceeds_body.ply")], 2,
         "declares 116 vertices but the body has 20"),
    Case("report_only_corrupt_lines",
         lambda f: ["report", str(FUZZ / "jsonl_only_corrupt.jsonl"), "--out", f.out("rep")], 2,
         "all 3 non-empty line(s) are corrupt"),
    # Sizes bounded so no option can take a command past 2 GB
    Case("complete_points_too_many", lambda f: ["complete", f.cloud(), "--points", "1000000"],
         2, "'--points'"),
    Case("complete_batch_too_big",
         lambda f: ["complete", f.cloud(), "--points", "100000", "--samples", "64"], 2,
         "more than 800000 points in one batch"),
    # Devices and FIFOs: refused by what they are, never read (no hang, no memory)
    Case("complete_dev_zero", lambda f: ["complete", "/dev/zero"], 2, "is a device"),
    Case("config_dev_zero", lambda f: [*BENCH, "--config", "/dev/zero"], 2, "is a device"),
    Case("config_fifo", lambda f: [*BENCH, "--config", f.fifo()], 2, "FIFO"),
    Case("results_dev_full", lambda f: [*BENCH, "--results", "/dev/full"], 2, "is a device"),
    Case("results_fifo", lambda f: [*BENCH, "--results", f.fifo()], 2, "FIFO"),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_error_line(case, tmp_path, capsys):
    code = main(case.argv(Files(tmp_path)))
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == case.code, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ") and case.needle in lines[0], lines[0]
    assert "Traceback" not in captured.err
    assert not (tmp_path / "out").exists(), "found before any output was made"


def test_catalogue_ids_are_unique_and_counted():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    doc = (Path(__file__).resolve().parents[2] / "docs" / "reliability.md").read_text()
    missing = [i for i in ids if f"`{i}`" not in doc]
    assert not missing, f"docs/reliability.md lacks rows for {missing}"
    assert f"{len(CASES)} cases, each a row" in doc, "the count in docs/reliability.md"


def test_complete_out_is_input_leaves_the_input(tmp_path):
    f = Files(tmp_path)
    path = Path(f.cloud())
    before = path.read_bytes()
    assert main(["complete", str(path), "--out", str(path)]) == 2
    assert path.read_bytes() == before


def test_workers_above_the_cores_warn_in_one_line(tmp_path, capsys):
    argv = ["benchmark", "-j", "1000", "--objects", "nope", "--results", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warning: --workers 1000 is more than")
    assert err[1].startswith("error: unknown object 'nope'") and len(err) == 2


@pytest.fixture
def dataset_with_a_two_point_record(tmp_path):
    from tactilekit.data import MeshRecord, write_manifest, write_shard

    rng = np.random.default_rng(1)
    records = []
    for i, n in enumerate([300, 2]):
        cloud = sphere_patch_cloud(rng, n=n, radius=0.03, cap=1.0)
        u = rng.normal(size=(256, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        records.append(MeshRecord(cloud, (0.5, 0, 0.03) + 0.03 * u, u, "ball", i, np.full(3, 0.06)))
    shard = "test-00000.npz"
    write_shard(tmp_path / shard, records)
    meta = {"seed": 1, "config": {}, "splits": {"test": [shard]}, "counts": {"test": 2}}
    write_manifest(tmp_path, **meta, complete=True)
    return tmp_path


def test_eval_completion_skips_a_two_point_sample_and_counts_it(
    dataset_with_a_two_point_record, capsys
):
    argv = ["eval-completion", str(dataset_with_a_two_point_record), "-c", "primitive"]
    assert main([*argv, "--points", "64", "--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    skips = [line for line in captured.err.splitlines() if line.startswith("skipped")]
    assert data["skipped"]["primitive"] == len(skips) >= 1
    assert all(s.startswith("skipped primitive on record 1 truncation ") for s in skips)
    # every sample is either evaluated or skipped and counted: 2 records x 10 levels
    assert data["results"]["primitive"]["by_category"]["all"]["n"] + len(skips) == 20


def test_report_headline_is_rounded(tmp_path, capsys):
    from tactilekit import defaults
    from tactilekit.bench.store import append_result

    store = tmp_path / "r.jsonl"
    arms = ((defaults.BASELINE_MODE, 10.0, 10), (defaults.DYNAMIC_MODES[0], 9.2697, 7))
    for mode, chamfer, n in arms:
        row = {"chamfer_mm": chamfer, "chamfer_norm": chamfer / 100, "contacts": 5}
        append_result(
            store,
            {
                "key": mode,
                "status": "ok",
                "trial": {"object": "ball-small", "mode": mode, "trial": 0, "policy": "coverage"},
                "final_chamfer_mm": chamfer,
                "interactions": n,
                "contact_volume_per_interaction_mm3": 100.0,
                "per_interaction": [row],
                "wall_time_s": 1.0,
            },
        )
    assert main(["report", str(store), "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    # GR 10 -> 7 interactions: the paper's GR/x - 1 is 43 %, 1 - x/GR is 30 %.
    assert "fewer interactions (GR/x - 1): 43 %" in out and "1 - x/GR: 30 %" in out
    assert "accuracy improvement (GR/x - 1): 8 %" in out and "1 - x/GR: 7 %" in out
    assert not re.search(r"\d\.\d{3,} %", out + (tmp_path / "rep" / "report.md").read_text())


def _peak_rss_mb(argv: list[str]) -> tuple[int, float, str]:
    code = (
        "import sys\n"
        "from tactilekit.cli import main\n"
        f"rc = main({argv!r})\n"
        # VmHWM, not getrusage's ru_maxrss: Linux carries ru_maxrss over from the
        # forking parent (a pytest process with torch loaded), VmHWM starts at the exec.
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
        "print(int(hwm.split()[1]) / 1024, file=sys.stderr)\n"
        "sys.exit(rc)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    lines = res.stderr.splitlines()
    return res.returncode, float(lines[-1]), "\n".join(lines[:-1])


@pytest.mark.parametrize(
    "argv",
    [["complete", "/dev/zero"], ["benchmark", "--config", "/dev/zero"]],
    ids=["complete_dev_zero", "config_dev_zero"],
)
def test_endless_input_is_refused_in_little_memory(argv):
    code, peak_mb, err = _peak_rss_mb(argv)
    assert code == 2 and err.startswith("error: ") and "is a device" in err
    assert peak_mb < 500, f"{peak_mb:.0f} MB"  # the promise is <= 2 GB; a refusal is ~150 MB


def test_no_pybullet_banner_under_quiet():
    res = subprocess.run(
        [sys.executable, "-c", "import tactilekit.sim.scene"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0 and "pybullet build time" not in res.stdout + res.stderr


def test_a_library_warning_is_one_line_and_quiet_hides_it(capsys):
    import warnings

    from tactilekit.cli.common import UI, warnings_as_lines

    for quiet in (False, True):
        with warnings.catch_warnings(), warnings_as_lines(UI(quiet=quiet)):
            warnings.simplefilter("always")
            warnings.warn("invalid value\nencountered [x]", RuntimeWarning, stacklevel=1)
        err = capsys.readouterr().err
        expected = "" if quiet else "warning: RuntimeWarning: invalid value encountered [x]\n"
        assert err == expected
