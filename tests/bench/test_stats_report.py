"""Statistics in the benchmark report, on small synthetic results files (no simulation):
bootstrap intervals, paired tests, touch budgets, touches-to-level, experiments kept
apart, seeds as repeated measures, .jsonl.gz, bad input."""

from __future__ import annotations

import gzip
import json
import re

import numpy as np
import pytest
from fake_episodes import episode_summary
from scipy.stats import wilcoxon
from typer.testing import CliRunner

from tactilekit.bench import stats
from tactilekit.bench.report import analyse, parse_budgets, parse_levels, report
from tactilekit.bench.store import read_store
from tactilekit.cli import build_app
from tactilekit.errors import InputError
from tactilekit.sensor_model import SensorModel

MODES = ("grasp-release", "finger-grazing", "palm-rolling")


def record(obj, mode, pose, run_seed, curve, sensor="ideal", converged=False, **extra):
    """One finished trial as the runner writes it; ``curve`` is the Chamfer in mm after
    each touch (None: no belief), normalised here by a 100 mm diagonal."""
    rows = [
        {
            "interaction": i,
            "contacts": 0 if c is None else 10,
            "contact_volume_mm3": 0.0 if c is None else 10.0,
            "chamfer_mm": c,
            "chamfer_norm": None if c is None else c / 100.0,
        }
        for i, c in enumerate(curve)
    ]
    key = f"{obj}|{mode}|{pose}|spvd|ompl|coverage|inspire"
    return {
        "schema_version": 1,
        "key": key,
        "trial": {
            "object": obj,
            "mode": mode,
            "trial": pose,
            "completer": "spvd",
            "planner": "ompl",
            "policy": "coverage",
            "gripper": "inspire",
            "run_seed": run_seed,
        },
        "seed": 1000 * run_seed + 7 * pose + MODES.index(mode),
        "sensor_model": SensorModel.resolve(sensor).as_dict(),
        "config": {"max_interactions": 6, "arm": True},
        "status": "ok",
        "interactions": len(curve),
        "converged": converged,
        "stop_reason": "converged" if converged else "max-interactions",
        "final_chamfer_mm": curve[-1],
        "contact_volume_per_interaction_mm3": 10.0,
        "per_interaction": rows,
        "wall_time_s": 1.0,
        **extra,
    }


def write(path, records, extra_lines=()):
    text = "".join(json.dumps(r) + "\n" for r in records) + "".join(extra_lines)
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


def design(sensor="ideal", scale=1.0, seeds=(0, 1), objects=("ball-small", "box-small")):
    """Every mode on every object x pose x seed; GR ends at 4 mm, FG 2 mm, PR 3 mm
    (times ``scale``), seeds differing by 0.2 mm; FG reaches 3 mm at touch 2."""
    out = []
    for obj in objects:
        for pose in range(5):
            for s in seeds:
                jitter = 0.2 * s + 0.01 * pose
                for mode, curve in (
                    ("grasp-release", [9, 8, 6, 5, 4.5, 4]),
                    ("finger-grazing", [9, 3, 2.5, 2.2, 2.1, 2]),
                    ("palm-rolling", [None, 7, 5, 3.5, 3.2, 3]),
                ):
                    c = [None if v is None else scale * (v + jitter) for v in curve]
                    out.append(record(obj, mode, pose, s, c, sensor))
    return out


# --- stats -----------------------------------------------------------------------


def test_bootstrap_interval_is_reproducible_and_holds_the_mean():
    v = np.random.default_rng(3).normal(5.0, 1.0, size=40)
    a, b = stats.bootstrap_mean(v), stats.bootstrap_mean(list(v))
    assert a == b  # a fixed seed: the same report every time
    assert a.lo < a.value < a.hi and a.value == pytest.approx(v.mean())
    # about 2 standard errors each side at n = 40
    se = v.std(ddof=1) / np.sqrt(len(v))
    assert a.hi - a.lo == pytest.approx(2 * 1.96 * se, rel=0.15)
    narrow = stats.bootstrap_mean(np.tile(v, 10))
    assert narrow.hi - narrow.lo < (a.hi - a.lo) / 2
    one = stats.bootstrap_mean([2.0, float("nan")])
    assert (one.value, one.lo, one.hi, one.n) == (2.0, None, None, 1)
    assert one.format() == "2.0" and a.format("{:.2f}").count("[") == 1
    assert stats.bootstrap_mean([]).format() == "-"


def test_wilcoxon_matches_scipy_and_counts_ties():
    rng = np.random.default_rng(1)
    a = rng.normal(0, 1, 20)
    b = a + rng.normal(0.5, 0.5, 20)
    t = stats.wilcoxon_paired(a, b)
    ref = wilcoxon(a - b)
    assert t.p == pytest.approx(ref.pvalue) and t.statistic == pytest.approx(ref.statistic)
    assert t.n == 20 and t.wins + t.ties + t.losses == 20
    same = stats.wilcoxon_paired([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same.p is None and same.ties == 3 and same.median_diff == 0.0
    with pytest.raises(ValueError, match="length"):
        stats.wilcoxon_paired([1.0], [1.0, 2.0])


def test_wilcoxon_with_ties_is_scipys_exact_permutation_p():
    from scipy.stats import PermutationMethod

    rng = np.random.default_rng(0)
    for n in (4, 9, 13):
        d = np.round(rng.normal(0.4, 1.0, n) * 2) / 2  # halves: ties and zeros
        t = stats.wilcoxon_paired(d, np.zeros(n))
        nz = d[d != 0]
        ref = wilcoxon(nz, method=PermutationMethod())
        assert t.p == pytest.approx(ref.pvalue) and t.statistic == pytest.approx(ref.statistic)
        assert t.ties == n - len(nz)


def test_wilcoxon_normal_approximation_beyond_exact_is_scipys():
    d = np.round(np.random.default_rng(2).normal(0.3, 1.0, 30) * 2) / 2
    nz = d[d != 0]
    t = stats.wilcoxon_paired(d, np.zeros_like(d))
    ref = wilcoxon(nz, method="asymptotic")
    assert t.p == pytest.approx(ref.pvalue, rel=1e-9) and t.statistic == ref.statistic


def test_holm_and_censored_medians():
    assert stats.holm([0.01, 0.04, None, 0.03]) == pytest.approx([0.03, 0.06, None, 0.06])
    assert stats.first_reaching([None, 6.0, 4.0, 5.0], 5.0) == 3
    assert stats.first_reaching([6.0, None], 5.0) is None
    assert stats.median_censored([1, 2, None]) == 2.0
    assert stats.median_censored([1, None]) is None  # half never got there
    assert stats.format_p(0.0004) == "<0.001" and stats.format_p(0.0123) == "0.012"


def test_a_mode_keeps_its_colour_whichever_modes_ran():
    from tactilekit.bench.report import arm_colours

    assert arm_colours(["grasp-release", "palm-rolling"]) == ["tab:blue", "tab:green"]
    three = arm_colours(["palm-rolling", "palm-rolling+spread", "mine"])
    assert three[0] == "tab:green" and len(set(three)) == 3


def test_budgets_and_levels_parse_and_refuse():
    assert parse_budgets("10, 1,3,3") == (1, 3, 10)
    lv = parse_levels("0.03,5mm")
    assert [(x.value, x.unit) for x in lv] == [(0.03, "diag"), (5.0, "mm")]
    for bad in ("0", "x", ""):
        with pytest.raises(InputError):
            parse_budgets(bad)
    for bad in ("1.5", "-2mm", "abc", "0"):
        with pytest.raises(InputError):
            parse_levels(bad)


# --- analysis ----------------------------------------------------------------------


def test_seeds_are_repeated_measures_of_a_cell():
    an = analyse(design(seeds=(0, 1, 2)))
    cells = an.cells["chamfer_mm"]
    assert len(cells.values) == 10  # 2 objects x 5 poses, not x 3 seeds
    gr = cells.values[("ball-small", 0)]["grasp-release"]
    assert gr == pytest.approx(4.0 + np.mean([0.0, 0.2, 0.4]))
    # the paired tests pair cells (10), not episodes (30)
    from tactilekit.bench.report import paired_tests

    (t,) = [x for x in paired_tests(an, ["chamfer_mm"]) if x["x"] == "finger-grazing"][:1]
    assert t["y"] == "grasp-release" and t["n"] == 10 and t["wins"] == 10
    assert t["median_diff"] == pytest.approx(-2.0)


def test_chamfer_at_budgets_carries_a_stopped_episode_forward():
    recs = design(seeds=(0,), objects=("ball-small",))
    # a PR episode that converged after 3 touches keeps its belief for the 5-touch budget
    early = record("ball-small", "palm-rolling", 0, 0, [None, 7.0, 2.0], converged=True)
    recs = [
        r for r in recs if not (r["trial"]["mode"] == "palm-rolling" and r["trial"]["trial"] == 0)
    ]
    an = analyse([*recs, early], budgets=(1, 3, 5), levels="0.03,5mm")
    pr = an.cells["chamfer_mm@5"].values[("ball-small", 0)]["palm-rolling"]
    assert pr == pytest.approx(2.0)
    # no belief after 1 touch: no value, not a zero
    assert "palm-rolling" not in an.cells["chamfer_mm@1"].values[("ball-small", 0)]
    m = next(
        x for x in an.measures if x["cell"] == ("ball-small", 0) and x["arm"] == "palm-rolling"
    )
    assert m["touches_to_5mm"] == 3 and m["touches_to_0.03diag"] == 3
    fg = next(x for x in an.measures if x["arm"] == "finger-grazing")
    gr = next(x for x in an.measures if x["arm"] == "grasp-release")
    assert fg["touches_to_0.03diag"] == 2
    assert gr["touches_to_0.03diag"] is None and gr["touches_to_0.03diag_censored"] == 7


# --- the report --------------------------------------------------------------------


def test_report_keeps_sensor_models_apart(tmp_path):
    path = write(tmp_path / "mixed.jsonl", design("ideal") + design("realistic", scale=3.0))
    out = report(path, tmp_path / "rep")
    ideal, real = out["experiments"]
    assert ideal["label"] == "sensor model ideal" and real["label"] == "sensor model realistic"
    # each section's means are its own: never the 2-and-6 average of 4 mm
    assert ideal["means"]["chamfer_mm"]["finger-grazing"]["mean"] == pytest.approx(2.1, abs=0.05)
    assert real["means"]["chamfer_mm"]["finger-grazing"]["mean"] == pytest.approx(6.3, abs=0.2)
    assert ideal["trials"] == real["trials"] == 60 and ideal["cells"] == 10
    assert ideal["seeds_per_cell"] == [2, 2]
    assert out["headline"] is None  # two experiments: no single headline
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Sensor model ideal" in md and "## Sensor model realistic" in md
    assert "never averaged together" in md
    for sub in ("sensor-model-ideal", "sensor-model-realistic"):
        assert (tmp_path / "rep" / sub / "fig6a_chamfer.png").is_file()
        assert f"]({sub}/fig6d_convergence.png)" in md
    # percentages rounded: no 7.302709069493529 %
    assert not re.search(r"\d\.\d{3,} ?%", md)
    assert "Per run seed" in md


def test_report_headline_intervals_and_paired_tables(tmp_path):
    path = write(tmp_path / "r.jsonl", design(seeds=(0,)))
    out = report(path, tmp_path / "rep")
    (exp,) = out["experiments"]
    h, ci = exp["headline"], exp["headline_ci"]
    # Chamfer GR ~4 vs dynamic (2 + 3) / 2 = 2.5: the paper's formula 4 / 2.5 - 1 = 60 %
    assert h["accuracy_improvement_paper_pct"] == pytest.approx(60.0, abs=1.0)
    lo, hi = ci["accuracy_improvement_paper_pct"]
    assert lo <= h["accuracy_improvement_paper_pct"] <= hi
    fg = next(
        t for t in exp["paired"] if t["measure"] == "chamfer_mm" and t["x"] == "finger-grazing"
    )
    assert fg["n"] == 10 and fg["p"] < 0.01
    assert {t["object"] for t in exp["per_object"]["tests"]} == {"ball-small", "box-small"}
    assert all("p_holm" in t for t in exp["per_object"]["tests"])
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| FG | " in md and "after 10" in md and "Chamfer <= 3 % of the diagonal" in md
    assert "touches to Chamfer <= 5 mm" in md
    assert out["table"] == exp["table"] and out["headline"] == h


def test_a_partial_store_headline_lies_in_its_interval(tmp_path):
    # a benchmark stopped part-way: the dynamic modes ran on one object only, where
    # grasping did well; the other object has grasp-release alone, and badly. Means
    # over each mode's own cells would compare the objects; the headline must be the
    # paired cells' figure, inside its interval.
    recs = [r for r in design(seeds=(0,)) if r["trial"]["object"] == "ball-small"]
    recs += [record("box-small", "grasp-release", pose, 0, [20, 15, 12]) for pose in range(5)]
    out = report(write(tmp_path / "r.jsonl", recs), tmp_path / "rep")
    (exp,) = out["experiments"]
    h, ci = exp["headline"], exp["headline_ci"]
    for key in ("accuracy_improvement_paper_pct", "accuracy_improvement_pct"):
        lo, hi = ci[key]
        assert lo <= h[key] <= hi, (key, h[key], ci[key])
    # ball-small alone: GR ~4 vs (2 + 3) / 2, as in the full design
    assert h["accuracy_improvement_paper_pct"] == pytest.approx(60.0, abs=1.0)


def test_report_reads_gzip_and_gives_the_same_numbers(tmp_path):
    recs = design(seeds=(0,))
    plain = report(write(tmp_path / "r.jsonl", recs), tmp_path / "a")
    gz = report(write(tmp_path / "r.jsonl.gz", recs), tmp_path / "b")
    assert gz["trials"] == plain["trials"] == 30 and gz["corrupt_lines"] == []
    assert gz["experiments"][0]["means"] == plain["experiments"][0]["means"]


def _failed_before_config(rec):
    """``rec`` as the runner writes a trial that raised before its episode ran."""
    out = {k: v for k, v in rec.items() if k in ("schema_version", "key", "trial", "seed")}
    out.update(sensor_model=rec["sensor_model"], robot_arm="ur5e", status="failed")
    return {**out, "error": "LinAlgError: singular"}


def test_duplicates_and_failed_lines_are_counted_not_pooled(tmp_path):
    recs = design(seeds=(0,))
    failed = {**recs[0], "seed": -1, "status": "failed", "error": "planner exploded"}
    path = write(tmp_path / "r.jsonl", [*recs, recs[0], failed])
    (exp,) = report(path, tmp_path / "rep")["experiments"]
    assert exp["trials"] == 30 and exp["duplicates"] == 1 and exp["failed"] == 1


def test_a_failure_that_a_resumed_run_finished_is_not_a_failure(tmp_path):
    recs = design(seeds=(0,))
    # the trial failed before writing its config, and the resumed run finished it
    path = write(tmp_path / "r.jsonl", [_failed_before_config(recs[0]), *recs])
    out = report(path, tmp_path / "rep")
    (exp,) = out["experiments"]
    assert exp["trials"] == 30 and exp["failed"] == 0 and out["failed"] == 0


def test_a_failure_without_config_joins_its_experiment(tmp_path):
    recs = design(seeds=(0,))
    path = write(tmp_path / "r.jsonl", [*recs[1:], _failed_before_config(recs[0])])
    (exp,) = report(path, tmp_path / "rep")["experiments"]
    assert exp["trials"] == 29 and exp["failed"] == 1


def test_cli_report_on_bad_files_exits_2_with_one_line(tmp_path):
    cli = CliRunner()
    cases = {
        "corrupt.jsonl": b'{"key": "a", "sta\nnot json\n',
        "corrupt.jsonl.gz": gzip.compress(b"garbage\n" * 50),
        "binary.jsonl": bytes(range(256)) * 4,
        "truncated.jsonl.gz": gzip.compress(b"x" * 100_000)[:60],
        "notrials.jsonl": b'{"schema_version": 1, "key": "k", "status": "ok"}\n',
    }
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        res = cli.invoke(build_app(), ["report", str(p), "--out", str(tmp_path / "o")])
        assert res.exit_code == 2, (name, res.stdout, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:"), (name, res.stderr)
    # a good .gz works, and its output rounds its percentages
    good = write(tmp_path / "good.jsonl.gz", design(seeds=(0,)))
    res = cli.invoke(build_app(), ["report", str(good), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.stderr
    assert "95 % CI" in res.stdout and not re.search(r"\d\.\d{3,} ?%", res.stdout)
    res = cli.invoke(build_app(), ["report", str(good), "--levels", "2"])
    assert res.exit_code == 2 and "level" in res.stderr


def test_benchmark_refuses_to_append_to_gzip(tmp_path):
    from tactilekit.bench.store import check_store

    gz = write(tmp_path / "r.jsonl.gz", design(seeds=(0,), objects=("ball-small",)))
    with pytest.raises(InputError, match="gzip"):
        check_store(gz)
    with pytest.raises(InputError, match="gzip"):
        check_store(tmp_path / "new.jsonl.gz")
    assert len(read_store(gz).results) == 15


# --- seeds in the runner -----------------------------------------------------------


def fake_episode(spec, ecfg, out=None):
    """What run_episode returns, without a simulator: a curve from the episode seed."""
    return None, episode_summary(spec, ecfg, 2.0 + (spec.seed % 100) / 100.0)


def test_seeds_resume_per_cell_seed_and_sensor_model(tmp_path, monkeypatch):
    import tactilekit.explore.run as explore_run
    from tactilekit.bench.runner import BenchConfig, Trial, run_benchmark, trial_seed

    monkeypatch.setattr(explore_run, "run_episode", fake_episode)
    base = dict(
        objects=("ball-small",), modes=("grasp-release", "palm-rolling"), trials=(0, 1), arm=False
    )
    path = tmp_path / "r.jsonl"
    counts = run_benchmark(path, BenchConfig(**base, seeds=(0, 1), sensor="ideal"))
    assert counts["trials"] == counts["done"] == 8
    recs = read_store(path).results
    assert {r["trial"]["run_seed"] for r in recs} == {0, 1}
    assert all(r["sensor_model"]["name"] == "ideal" for r in recs)
    # one seed keeps the keys and episode seeds of the runs before --seeds
    t = Trial("ball-small", "grasp-release", 0)
    assert t.key == "ball-small|grasp-release|0|spvd|ompl|coverage|inspire"
    r0 = next(r for r in recs if r["key"] == t.key and r["trial"]["run_seed"] == 0)
    assert r0["seed"] == trial_seed(0, t.key)
    # nothing twice; a third seed adds only its own trials
    assert run_benchmark(path, BenchConfig(**base, seeds=(0, 1), sensor="ideal"))["done"] == 8
    more = run_benchmark(path, BenchConfig(**base, seeds=(0, 1, 2), sensor="ideal"))
    assert more["trials"] == 12 and len(read_store(path).results) == 12
    # another sensor model is another experiment in the same file, run in full
    other = run_benchmark(path, BenchConfig(**base, seeds=(0,), sensor="realistic"))
    assert other["trials"] == 4 and len(read_store(path).results) == 16
    out = report(path, tmp_path / "rep")
    assert [e["trials"] for e in out["experiments"]] == [12, 4]
    assert out["experiments"][0]["seeds_per_cell"] == [3, 3]


def test_cli_seeds_count_list_and_conflicts(tmp_path, monkeypatch):
    import tactilekit.bench.runner as runner

    seen = []

    def fake_run(results, cfg, **kwargs):
        seen.append(cfg)
        return {"trials": 0, "done": 0, "failed": 0, "corrupt_lines": [], "other_version": 0}

    monkeypatch.setattr(runner, "run_benchmark", fake_run)
    base = [
        "benchmark",
        "--results",
        str(tmp_path / "r.jsonl"),
        "--objects",
        "ball-small",
        "--modes",
        "grasp",
        "--floating",
    ]
    cli = CliRunner()
    res = cli.invoke(build_app(), [*base, "--seeds", "3", "--seed", "5"])
    assert res.exit_code == 0, res.stderr
    assert seen[-1].seeds == (5, 6, 7) and len(seen[-1].trial_list()) == 15
    res = cli.invoke(build_app(), [*base, "--seeds", "4,1,4"])
    assert res.exit_code == 0 and seen[-1].seeds == (4, 1)
    for bad, msg in (
        (["--seeds", "1,2", "--seed", "3"], "not both"),
        (["--seeds", "0"], "1..1000"),
        (["--seeds", "a,b"], "integers"),
        (["--seeds", "two"], "number of seeds"),
        (["--results", str(tmp_path / "r.jsonl.gz")], "gzip"),
    ):
        res = cli.invoke(build_app(), [*base, *bad])
        assert res.exit_code == 2 and msg in res.stderr, (bad, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1
    config = tmp_path / "bench.json"
    config.write_text(json.dumps({"seeds": [2, 9]}))
    res = cli.invoke(build_app(), [*base, "--config", str(config)])
    assert res.exit_code == 0 and seen[-1].seeds == (2, 9)
    config.write_text(json.dumps({"seeds": 0}))
    res = cli.invoke(build_app(), [*base, "--config", str(config)])
    assert res.exit_code == 2 and "seeds must be" in res.stderr
