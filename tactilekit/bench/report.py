"""Table I and Fig. 6 of the paper from a results store."""

from __future__ import annotations

import itertools
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults
from ..errors import InputError
from ..fileio import output_dir
from .store import read_store

SHORT = defaults.MODE_LABELS
PAPER = defaults.PAPER
PAPER_TABLE = defaults.PAPER_TABLE
PAPER_MODES = defaults.PAPER_MODES


def paper_measures(agg: dict[str, Any]) -> tuple[str, str]:
    """The keys of ``agg`` that measure what the paper's Table I does, where the results
    carry them: Chamfer on the dense ground truth (else on the 2048-point one) divided by
    the bounding-box diagonal, and the accumulated cloud's volume per interaction (else
    the older per-touch mean)."""
    chamfer = "chamfer_dense_norm" if agg.get("chamfer_dense_norm") else "chamfer_norm"
    volume = "cloud_volume_mm3" if agg.get("cloud_volume_mm3") else "volume_mm3"
    return chamfer, volume


def beside_paper(agg: dict[str, Any]) -> str:
    """Table I of this run beside the paper's, per object and mode: normalised Chamfer
    (ours: Chamfer / ground-truth bounding-box diagonal), interactions, contact volume
    (see :func:`paper_measures` for which of ours)."""
    chamfer, volume = paper_measures(agg)
    metrics = (
        (chamfer, 0, "{:.3f}"),
        ("interactions", 3, "{:.1f}"),
        (volume, 6, "{:.0f}"),
    )
    head = ["object"]
    for label in ("Chamfer", "interactions", "volume mm^3"):
        head += [f"{label} {SHORT[m]} sim / paper" for m in PAPER_MODES]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    sums: dict[tuple[str, str], list[float]] = defaultdict(list)
    for obj, paper in PAPER_TABLE.items():
        cells = [obj]
        for key, offset, fmt in metrics:
            for k, m in enumerate(PAPER_MODES):
                ours = agg.get(key, {}).get(obj, {}).get(m)
                if ours is not None:
                    sums[(key, m)].append(ours)
                cells.append(
                    ("-" if ours is None else fmt.format(ours))
                    + " / "
                    + fmt.format(paper[offset + k])
                )
        lines.append("| " + " | ".join(cells) + " |")
    cells = ["**mean**"]
    for key, offset, fmt in metrics:
        for k, m in enumerate(PAPER_MODES):
            ours = sums.get((key, m))
            paper = np.mean([p[offset + k] for p in PAPER_TABLE.values()])
            cells.append(
                ("-" if not ours else fmt.format(np.mean(ours))) + " / " + fmt.format(paper)
            )
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def short(arm: str) -> str:
    """``palm-rolling+spread`` -> ``PR+spread``: the paper's abbreviations for the modes."""
    mode, _, policy = arm.partition("+")
    return SHORT.get(mode, mode) + (f"+{policy}" if policy else "")


def _arm(r: dict[str, Any]) -> str:
    t = r["trial"]
    return t["mode"] if t.get("policy", "coverage") == "coverage" else f"{t['mode']}+{t['policy']}"


def aggregate(results: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """metric -> object -> arm -> mean over trials."""
    acc: dict[str, dict[str, dict[str, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    for r in results:
        if r.get("status") != "ok":
            continue
        obj, arm = r["trial"]["object"], _arm(r)
        if r.get("final_chamfer_mm") is not None:
            acc["chamfer_mm"][obj][arm].append(r["final_chamfer_mm"])
            last = r["per_interaction"][-1]
            if last.get("chamfer_norm") is not None:
                acc["chamfer_norm"][obj][arm].append(last["chamfer_norm"])
        acc["interactions"][obj][arm].append(r["interactions"])
        acc["volume_mm3"][obj][arm].append(r["contact_volume_per_interaction_mm3"])
        # the paper's measures, in results that carry them
        for key, summary_key in (
            ("cloud_volume_mm3", "cloud_volume_per_interaction_mm3"),
            ("chamfer_dense_mm", "final_chamfer_dense_mm"),
            ("chamfer_dense_norm", "final_chamfer_dense_norm"),
            ("chamfer_model_frame", "final_chamfer_model_frame"),
        ):
            if r.get(summary_key) is not None:
                acc[key][obj][arm].append(r[summary_key])
    return {
        m: {o: {a: float(np.mean(v)) for a, v in d.items()} for o, d in objs.items()}
        for m, objs in acc.items()
    }


def table_markdown(agg: dict[str, Any], arms: list[str]) -> str:
    """Table I: Chamfer (mm), interactions to converge, contact volume; best in bold."""
    metrics = [
        ("chamfer_mm", "Chamfer (mm)", min),
        ("interactions", "# interactions", min),
        ("volume_mm3", "contact volume (mm^3)", max),
    ]
    head = (
        "| object | "
        + " | ".join(f"{label} {short(a)}" for _, label, _ in metrics for a in arms)
        + " |"
    )
    lines = [head, "|---" * (1 + len(metrics) * len(arms)) + "|"]
    objects = sorted({o for m in agg.values() for o in m})
    for o in [*objects, "mean"]:
        cells = []
        for key, _, best_fn in metrics:
            table = agg.get(key, {})
            if o == "mean":
                vals = {
                    a: float(np.mean([table[x][a] for x in table if a in table[x]]))
                    for a in arms
                    if any(a in table[x] for x in table)
                }
            else:
                vals = table.get(o, {})
            best = best_fn(vals.values()) if vals else None
            for a in arms:
                v = vals.get(a)
                s = "-" if v is None else (f"{v:.1f}" if key != "volume_mm3" else f"{v:.0f}")
                cells.append(f"**{s}**" if v is not None and v == best else s)
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def gain_pct(baseline: float, x: float, formula: str = "paper") -> float:
    """How much better ``x`` is than ``baseline`` for a lower-is-better measure, percent.

    ``paper``: ``100 (baseline / x - 1)``, the formula of the paper's 34 % and 55 %
    (how many times the baseline's amount, less one); ``reduction``: ``100 (1 - x /
    baseline)``, the share of the baseline's amount saved. The same pair of numbers
    reads larger under ``paper``: 11.2 vs 8.4 interactions is 33 % or 25 %.
    """
    if formula == "paper":
        return 100.0 * (baseline / x - 1.0)
    if formula == "reduction":
        return 100.0 * (1.0 - x / baseline)
    raise InputError(f"formula must be 'paper' or 'reduction', got {formula!r}")


def headline(agg: dict[str, Any]) -> dict[str, float | None]:
    """Fewer interactions and accuracy improvement of the dynamic modes over grasping.

    ``*_pct`` are reductions, ``1 - dynamic / GR`` (the figures of earlier reports);
    ``*_paper_pct`` use the paper's formula, ``GR / dynamic - 1`` (:func:`gain_pct`).
    """

    def mean(metric: str, arm: str) -> float | None:
        vals = [d[arm] for d in agg.get(metric, {}).values() if arm in d]
        return float(np.mean(vals)) if vals else None

    out: dict[str, float | None] = dict.fromkeys(
        (
            "fewer_interactions_pct",
            "accuracy_improvement_pct",
            "fewer_interactions_paper_pct",
            "accuracy_improvement_paper_pct",
        )
    )
    measures = (("fewer_interactions", "interactions"), ("accuracy_improvement", "chamfer_mm"))
    for name, metric in measures:
        gr = mean(metric, defaults.BASELINE_MODE)
        dyn = [v for v in (mean(metric, m) for m in defaults.DYNAMIC_MODES) if v is not None]
        x = float(np.mean(dyn)) if dyn else 0.0
        if gr and x > 0:
            out[f"{name}_pct"] = gain_pct(gr, x, "reduction")
            out[f"{name}_paper_pct"] = gain_pct(gr, x)
    return out


PARTS = ("completion", "candidates", "ik", "validity", "planning")


def timing(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-trial wall time and the decision step over every interaction of every trial.

    The decision step of interaction i is what chose its touch: the completion after
    interaction i-1 plus candidates, IK, validity and planning (the timings a row carries
    belong to the decision that led to it).
    """
    trial_s = [r["wall_time_s"] for r in results if "wall_time_s" in r]
    parts: dict[str, list[float]] = {p: [] for p in PARTS}
    decision = []
    for r in results:
        rows = r.get("per_interaction", [])
        for prev, row in itertools.pairwise(rows):
            if "time_planning_s" not in row and "time_ik_s" not in row:
                continue  # a floating gripper, or no decision was made
            d = prev.get("time_completion_s", 0.0)
            for p in PARTS[1:]:
                if f"time_{p}_s" in row:
                    parts[p].append(row[f"time_{p}_s"])
                    d += row[f"time_{p}_s"]
            parts["completion"].append(prev.get("time_completion_s", 0.0))
            decision.append(d)

    def stats(v: list[float]) -> dict[str, float] | None:
        if not v:
            return None
        a = np.asarray(v, float)
        return {
            "median": float(np.median(a)),
            "mean": float(a.mean()),
            "p95": float(np.percentile(a, 95)),
            "max": float(a.max()),
            "n": len(a),
        }

    return {
        "trial_s": stats(trial_s),
        "trial_total_s": float(np.sum(trial_s)) if trial_s else None,
        "decision_s": stats(decision),
        "parts_s": {p: stats(v) for p, v in parts.items() if v},
    }


def episode_stats(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per arm: trials, share converged, stop reasons, share of touches that sensed nothing."""
    acc: dict[str, dict[str, Any]] = {}
    for r in results:
        a = acc.setdefault(
            _arm(r), {"trials": 0, "converged": 0, "touches": 0, "empty": 0, "stop_reasons": {}}
        )
        a["trials"] += 1
        a["converged"] += bool(r.get("converged"))
        reason = str(r.get("stop_reason", "?")).split(" (")[0]
        a["stop_reasons"][reason] = a["stop_reasons"].get(reason, 0) + 1
        rows = r.get("per_interaction", [])
        a["touches"] += len(rows)
        a["empty"] += sum(1 for x in rows if not x.get("contacts"))
    for a in acc.values():
        a["converged_pct"] = 100.0 * a["converged"] / max(a["trials"], 1)
        a["empty_touch_pct"] = 100.0 * a["empty"] / max(a["touches"], 1)
    return acc


def figures(results: list[dict[str, Any]], agg: dict[str, Any], arms: list[str], out: Path):
    """Fig. 6 (a)-(d): Chamfer, interactions, contact volume per mode; Chamfer vs time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    volume = paper_measures(agg)[1]
    for key, label, name in (
        ("chamfer_mm", "final Chamfer distance (mm)", "fig6a_chamfer"),
        ("interactions", "interactions to converge", "fig6b_interactions"),
        (
            volume,
            "accumulated contact volume / interactions (mm^3)"
            if volume == "cloud_volume_mm3"
            else "contact volume per interaction (mm^3)",
            "fig6c_contact_volume",
        ),
    ):
        table = agg.get(key, {})
        fig, ax = plt.subplots(figsize=(5, 3.6))
        vals = [[table[o][a] for o in table if a in table[o]] for a in arms]
        ax.bar(
            [short(a) for a in arms],
            [np.mean(v) if v else 0 for v in vals],
            yerr=[np.std(v) if v else 0 for v in vals],
            capsize=4,
            color=["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"][: len(arms)],
        )
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        p = out / f"{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for a in arms:
        curves = [
            [row.get("chamfer_mm") for row in r["per_interaction"]]
            for r in results
            if r.get("status") == "ok" and _arm(r) == a
        ]
        if not curves:
            continue
        n = max(len(c) for c in curves)
        # A converged episode keeps its last belief: carry it forward to the end.
        filled = np.array([[c[min(i, len(c) - 1)] or np.nan for i in range(n)] for c in curves])
        ax.plot(np.arange(n), np.nanmean(filled, axis=0), "o-", ms=3, label=short(a))
    ax.set_xlabel("interaction")
    ax.set_ylabel("Chamfer distance (mm)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out / "fig6d_convergence.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def report(results_path: str | Path, out: str | Path) -> dict[str, Any]:
    """Write report.md and the figures into ``out``; returns the numbers shown.

    Raises
    ------
    InputError
      A store that holds no result at all (empty, or every line corrupt): an empty
      report would read as a run with nothing in it.
    """
    store = read_store(results_path)
    if not store.results:
        what = (
            f"all {len(store.corrupt_lines)} non-empty line(s) are corrupt"
            if store.corrupt_lines
            else "it holds no results"
        )
        if store.other_version:
            what += f" ({store.other_version} of another schema version)"
        raise InputError(f"nothing to report in {results_path}: {what}")
    ok = [r for r in store.results if r.get("status") == "ok"]
    agg = aggregate(ok)
    arms = sorted(
        {_arm(r) for r in ok},
        key=lambda a: (list(SHORT).index(a.split("+")[0]) if a.split("+")[0] in SHORT else 9, a),
    )
    out = output_dir(out, "report folder")
    table = table_markdown(agg, arms)
    head = headline(agg)
    pics = figures(ok, agg, arms, out) if ok else []
    times = [r["wall_time_s"] for r in ok if "wall_time_s" in r]
    md = [
        "# Benchmark report",
        "",
        f"{len(ok)} finished trials ({len(store.results) - len(ok)} failed,"
        f" {len(store.corrupt_lines)} corrupt lines skipped).",
        "",
        table,
        "",
        "| headline | this run, paper's formula GR/x - 1 | paper | this run, 1 - x/GR |",
        "|---|---|---|---|",
        f"| fewer interactions, dynamic modes vs {defaults.BASELINE_MODE} |"
        f" {_pct(head['fewer_interactions_paper_pct'])} | {PAPER['fewer_interactions_pct']} % |"
        f" {_pct(head['fewer_interactions_pct'])} |",
        f"| accuracy improvement (Chamfer) | {_pct(head['accuracy_improvement_paper_pct'])}"
        f" | {PAPER['accuracy_improvement_pct']} % | {_pct(head['accuracy_improvement_pct'])} |",
        "",
    ]
    stats = episode_stats(ok)
    chamfer_key, volume_key = paper_measures(agg)
    md += [
        "",
        "Beside the paper's Table I (real robot); Chamfer here is "
        + (
            "on a 16 384-point ground truth"
            if chamfer_key == "chamfer_dense_norm"
            else "on a 2048-point ground truth"
        )
        + " / its bounding-box diagonal, contact volume "
        + (
            "the accumulated cloud at 1 mm / interactions (the paper's)"
            if volume_key == "cloud_volume_mm3"
            else "the mean of per-touch volumes (not the paper's measure)"
        )
        + ":",
        "",
        beside_paper(agg),
        "",
    ]
    md += [
        "| arm | trials | converged | stop reasons | touches that sensed nothing |",
        "|---|---|---|---|---|",
    ]
    for a in arms:
        e = stats[a]
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(e["stop_reasons"].items()))
        md.append(
            f"| {short(a)} | {e['trials']} | {e['converged_pct']:.0f} % | {reasons} |"
            f" {e['empty_touch_pct']:.0f} % |"
        )
    tm = timing(ok)
    if tm["trial_s"]:
        t = tm["trial_s"]
        md += [
            "",
            f"Time per trial: median {t['median']:.1f} s, mean {t['mean']:.1f} s, max"
            f" {t['max']:.1f} s; {tm['trial_total_s'] / 60:.1f} min of trial time in all.",
        ]
    if tm["decision_s"]:
        md += ["", "| decision step part | median | p95 | max |", "|---|---|---|---|"]
        for p, v in [*tm["parts_s"].items(), ("**decision step**", tm["decision_s"])]:
            md.append(f"| {p} | {v['median']:.2f} s | {v['p95']:.2f} s | {v['max']:.2f} s |")
    md.append("")
    (out / "report.md").write_text("\n".join(md) + "\n")
    return {
        "trials": len(ok),
        "failed": len(store.results) - len(ok),
        "corrupt_lines": store.corrupt_lines,
        "table": table,
        "headline": head,
        "figures": [str(p) for p in pics],
        "report": str(out / "report.md"),
        "median_trial_s": float(np.median(times)) if times else None,
        "episodes": stats,
        "timing": tm,
    }


def format_pct(v: float | None) -> str:
    """A headline percentage as shown: whole percent (``'7 %'``), ``'-'`` when absent."""
    return "-" if v is None else f"{v:.0f} %"


_pct = format_pct
