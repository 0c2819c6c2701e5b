"""Table I and Fig. 6 of the paper from a results store, with intervals and paired tests.

A store may hold several experiments: results of different sensor models (or of
different completers, planners, grippers or interaction caps) are reported in separate
sections, never averaged together (:func:`split_experiments`). Within one experiment
the unit of every mean, interval and test is the *cell*, one object from one initial
pose; several seeds of a cell are repeated measures, averaged within it first
(:mod:`tactilekit.bench.stats`).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults
from ..errors import InputError
from ..fileio import output_dir
from . import stats as st
from .store import arm_of, read_store, sensor_id, sensor_of, trial_identity

SHORT = defaults.MODE_LABELS
PAPER = defaults.PAPER
PAPER_TABLE = defaults.PAPER_TABLE
PAPER_MODES = defaults.PAPER_MODES

#: Touch budgets at which the report gives the Chamfer distance reached (Fig. 6d's
#: curve read at fixed points): a speed measure that does not depend on the stopping rule.
BUDGETS = (1, 3, 5, 10)
#: Accuracy levels for "touches to reach": a fraction of the ground truth's bounding-box
#: diagonal (normalised Chamfer), or ``"5mm"`` for an absolute Chamfer distance.
LEVELS = ("0.05", "0.03", "5mm")


@dataclass(frozen=True)
class Level:
    """An accuracy level a belief reaches: Chamfer at most ``value`` mm (``unit`` "mm")
    or at most ``value`` times the ground truth's bounding-box diagonal ("diag")."""

    value: float
    unit: str

    @property
    def key(self) -> str:
        return f"touches_to_{self.value:g}{'mm' if self.unit == 'mm' else 'diag'}"

    @property
    def label(self) -> str:
        if self.unit == "mm":
            return f"Chamfer <= {self.value:g} mm"
        return f"Chamfer <= {100 * self.value:g} % of the diagonal"


def parse_levels(spec: str | Sequence[str | Level]) -> tuple[Level, ...]:
    """``"0.03,5mm"`` (or a list of such items) as levels; InputError on a bad item.

    A bare number is a fraction of the bounding-box diagonal, in (0, 1); ``NNmm`` is a
    Chamfer distance in mm, in (0, 1000).
    """
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = []
    for raw in items:
        if isinstance(raw, Level):  # already parsed
            out.append(raw)
            continue
        item = str(raw).strip()
        if not item:
            continue
        mm = item.lower().endswith("mm")
        try:
            v = float(item[:-2] if mm else item)
        except ValueError:
            raise InputError(
                f"a level is a fraction of the diagonal (0.03) or a distance in mm (5mm),"
                f" got {item!r}"
            ) from None
        high = 1000.0 if mm else 1.0
        if not (math.isfinite(v) and 0 < v < high):
            raise InputError(
                f"level {item!r} must be above 0 and below {high:g}"
                + (" mm" if mm else " (a fraction of the diagonal)")
            )
        out.append(Level(v, "mm" if mm else "diag"))
    if not out:
        raise InputError(f"no level given (got {spec!r})")
    return tuple(dict.fromkeys(out))


def parse_budgets(spec: str | Sequence[int]) -> tuple[int, ...]:
    """``"1,3,5,10"`` (or a list) as sorted touch budgets, each in 1..1000."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = set()
    for item in items:
        if isinstance(item, str) and not item.strip():
            continue
        try:
            b = int(item)
        except (TypeError, ValueError):
            raise InputError(f"a touch budget is a whole number of touches, got {item!r}") from None
        if not 1 <= b <= 1000:
            raise InputError(f"a touch budget must be in 1..1000, got {b}")
        out.add(b)
    if not out:
        raise InputError(f"no touch budget given (got {spec!r})")
    return tuple(sorted(out))


def short(arm: str) -> str:
    """``palm-rolling+spread`` -> ``PR+spread``: the paper's abbreviations for the modes."""
    mode, _, policy = arm.partition("+")
    return SHORT.get(mode, mode) + (f"+{policy}" if policy else "")


def _arm(r: dict[str, Any]) -> str:
    t = r["trial"]
    return t["mode"] if t.get("policy", "coverage") == "coverage" else f"{t['mode']}+{t['policy']}"


def _arm_order(arms: set[str]) -> list[str]:
    def rank(a: str) -> tuple[int, str]:
        mode = a.split("+")[0]
        return (list(SHORT).index(mode) if mode in SHORT else 9, a)

    return sorted(arms, key=rank)


def _cell(r: dict[str, Any]) -> tuple[str, Any]:
    """A result's cell: its object and initial pose."""
    return (r["trial"]["object"], r["trial"].get("trial"))


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def _series(rows: list[dict[str, Any]], key: str) -> list[float | None]:
    return [_num(row.get(key)) for row in rows]


def _at_budget(series: list[float | None], b: int) -> float | None:
    """The measure of the belief held after ``b`` touches: the last one made by then.

    An episode that stopped before ``b`` touches (converged, or no plan) keeps its final
    belief, as it would if it had been asked to go on and refused.
    """
    for v in reversed(series[:b]):
        if v is not None:
            return v
    return None


def _measures(
    r: dict[str, Any], budgets: Sequence[int], levels: Sequence[Level], norm_key: str
) -> dict[str, float | None]:
    """One finished trial's numbers, by measure name (None where it has none)."""
    rows = r.get("per_interaction") or []
    m: dict[str, float | None] = {
        "interactions": _num(r.get("interactions")),
        "volume_mm3": _num(r.get("contact_volume_per_interaction_mm3")),
        "converged": 1.0 if r.get("converged") else 0.0,
    }
    if r.get("final_chamfer_mm") is not None:
        m["chamfer_mm"] = _num(r["final_chamfer_mm"])
        if rows and rows[-1].get("chamfer_norm") is not None:
            m["chamfer_norm"] = _num(rows[-1]["chamfer_norm"])
    # the paper's measures, in results that carry them
    for key, summary_key in (
        ("cloud_volume_mm3", "cloud_volume_per_interaction_mm3"),
        ("chamfer_dense_mm", "final_chamfer_dense_mm"),
        ("chamfer_dense_norm", "final_chamfer_dense_norm"),
        ("chamfer_model_frame", "final_chamfer_model_frame"),
    ):
        if r.get(summary_key) is not None:
            m[key] = _num(r[summary_key])
    mm, norm = _series(rows, "chamfer_mm"), _series(rows, norm_key)
    for b in budgets:
        m[f"chamfer_mm@{b}"] = _at_budget(mm, b)
        m[f"chamfer_norm@{b}"] = _at_budget(norm, b)
    cap = _cap(r)
    for lv in levels:
        hit = st.first_reaching(mm if lv.unit == "mm" else norm, lv.value)
        # not reached within the episode: counted one past the cap, so that rank tests
        # place it after every episode that got there
        m[lv.key] = float(hit) if hit is not None else None
        m[lv.key + "_censored"] = float(hit) if hit is not None else float(cap + 1)
    return m


def _cap(r: dict[str, Any]) -> int:
    cfg = r.get("config") if isinstance(r.get("config"), dict) else {}
    cap = cfg.get("max_interactions")
    return int(cap) if isinstance(cap, int) else len(r.get("per_interaction") or [])


def _norm_key(results: list[dict[str, Any]]) -> str:
    """The per-touch normalised Chamfer the results carry: dense where every belief has
    it, else on the 2048-point ground truth."""
    rows = [row for r in results for row in r.get("per_interaction") or []]
    with_belief = [row for row in rows if row.get("chamfer_norm") is not None]
    if with_belief and all(row.get("chamfer_dense_norm") is not None for row in with_belief):
        return "chamfer_dense_norm"
    return "chamfer_norm"


@dataclass
class Cells:
    """One measure of one experiment: cell -> arm -> the mean over the cell's seeds."""

    values: dict[tuple[str, Any], dict[str, float]]

    def objects(self) -> list[str]:
        return sorted({c[0] for c in self.values})

    def of(self, arm: str, obj: str | None = None) -> list[float]:
        return [d[arm] for c, d in self.values.items() if arm in d and (obj is None or c[0] == obj)]

    def pairs(self, a: str, b: str, obj: str | None = None) -> tuple[list[float], list[float]]:
        cells = [
            d for c, d in self.values.items() if a in d and b in d and (obj is None or c[0] == obj)
        ]
        return [d[a] for d in cells], [d[b] for d in cells]


@dataclass
class Analysis:
    """The numbers of one experiment's report (:func:`analyse`)."""

    results: list[dict[str, Any]]
    arms: list[str]
    budgets: tuple[int, ...]
    levels: tuple[Level, ...]
    norm_key: str
    measures: list[dict[str, Any]] = field(default_factory=list)
    cells: dict[str, Cells] = field(default_factory=dict)

    def agg(self) -> dict[str, dict[str, dict[str, float]]]:
        """measure -> object -> arm -> mean over the object's cells."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for key, cells in self.cells.items():
            table: dict[str, dict[str, float]] = {}
            for obj in cells.objects():
                for a in self.arms:
                    v = cells.of(a, obj)
                    if v:
                        table.setdefault(obj, {})[a] = float(np.mean(v))
            if table:
                out[key] = table
        return out

    def interval(self, key: str, arm: str, obj: str | None = None) -> st.Interval:
        """The mean of a measure with its bootstrap interval over the cells (of ``obj``)."""
        cells = self.cells.get(key)
        return st.bootstrap_mean(cells.of(arm, obj) if cells else [])


def analyse(
    results: list[dict[str, Any]],
    budgets: Sequence[int] = BUDGETS,
    levels: Sequence[str | Level] | str = LEVELS,
) -> Analysis:
    """Per-trial measures of finished ``results`` of one experiment, pooled into cells."""
    lv = parse_levels(levels)
    ok = [r for r in results if r.get("status") == "ok"]
    a = Analysis(ok, _arm_order({_arm(r) for r in ok}), tuple(budgets), lv, _norm_key(ok))
    for r in ok:
        a.measures.append(
            {"cell": _cell(r), "arm": _arm(r), **_measures(r, a.budgets, a.levels, a.norm_key)}
        )
    keys = {k for m in a.measures for k in m if k not in ("cell", "arm")}
    for key in sorted(keys):
        cm = st.cell_means((m["cell"], m["arm"], m.get(key)) for m in a.measures)
        if cm:
            a.cells[key] = Cells(cm)
    return a


def aggregate(results: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """metric -> object -> arm -> mean over the object's initial poses (each pose's
    seeds averaged first). ``results`` must be of one experiment (:func:`split_experiments`)."""
    return analyse(results).agg()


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


def beside_paper_intervals(an: Analysis) -> str:
    """Table I beside the paper's, one table per measure, each of our means with its
    95 % bootstrap interval over the object's cells (initial poses)."""
    agg = an.agg()
    chamfer, volume = paper_measures(agg)
    out = []
    for key, offset, fmt, label in (
        (chamfer, 0, "{:.3f}", "Normalised Chamfer"),
        ("interactions", 3, "{:.1f}", "Interactions to converge"),
        (volume, 6, "{:.0f}", "Contact volume per interaction (mm^3)"),
    ):
        head = ["object", *(f"{SHORT[m]} sim [95 % CI] / paper" for m in PAPER_MODES)]
        lines = [
            f"{label}:",
            "",
            "| " + " | ".join(head) + " |",
            "|---" * len(head) + "|",
        ]
        for obj, paper in [*PAPER_TABLE.items(), ("**mean**", None)]:
            cells = [obj]
            for k, m in enumerate(PAPER_MODES):
                iv = an.interval(key, m, None if paper is None else obj)
                ref = (
                    np.mean([p[offset + k] for p in PAPER_TABLE.values()])
                    if paper is None
                    else paper[offset + k]
                )
                cells.append(f"{iv.format(fmt)} / {fmt.format(ref)}")
            lines.append("| " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out)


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


def headline_intervals(an: Analysis) -> dict[str, st.Interval | None]:
    """The headline's four figures (:func:`headline`) with 95 % intervals from
    resampling whole cells, each with all of grasp-release and the dynamic modes (a
    paired bootstrap: a resample keeps a cell's modes together)."""
    out: dict[str, st.Interval | None] = {}
    dyn = [m for m in defaults.DYNAMIC_MODES if m in an.arms]
    for name, metric in (
        ("fewer_interactions", "interactions"),
        ("accuracy_improvement", "chamfer_mm"),
    ):
        cells = an.cells.get(metric)
        rows = (
            [
                [d[defaults.BASELINE_MODE], *(d[m] for m in dyn)]
                for d in cells.values.values()
                if defaults.BASELINE_MODE in d and all(m in d for m in dyn)
            ]
            if cells and dyn
            else []
        )
        for suffix, formula in (("_paper_pct", "paper"), ("_pct", "reduction")):
            if not rows:
                out[name + suffix] = None
                continue

            def stat(tab: np.ndarray, formula: str = formula) -> np.ndarray:
                gr = tab[..., 0].mean(axis=-1)
                x = tab[..., 1:].mean(axis=-2).mean(axis=-1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    return 100.0 * (gr / x - 1.0) if formula == "paper" else 100.0 * (1.0 - x / gr)

            out[name + suffix] = st.bootstrap_rows(np.asarray(rows, float), stat)
    return out


def _measure_label(key: str, an: Analysis) -> str:
    dense = " (dense)" if an.norm_key == "chamfer_dense_norm" else ""
    if key.startswith("chamfer_norm@"):
        return f"normalised Chamfer{dense} after {_touches(key.split('@')[1])}"
    if key.startswith("chamfer_mm@"):
        return f"Chamfer (mm) after {_touches(key.split('@')[1])}"
    for lv in an.levels:
        if key == lv.key + "_censored":
            return f"touches to {lv.label}"
    return {
        "chamfer_mm": "final Chamfer (mm)",
        "chamfer_norm": "final normalised Chamfer",
        "chamfer_dense_norm": "final normalised Chamfer (dense)",
        "interactions": "interactions to converge",
        "volume_mm3": "contact volume per interaction (mm^3)",
        "cloud_volume_mm3": "accumulated contact volume / interactions (mm^3)",
    }.get(key, key)


def _touches(n: Any) -> str:
    return f"{n} touch" if str(n) == "1" else f"{n} touches"


def _signed(fmt: str, v: float) -> str:
    """``fmt`` of ``v``, without the minus sign of a value that rounds to zero."""
    s = fmt.format(v)
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def _fmt_for(key: str) -> str:
    if "norm" in key:
        return "{:.3f}"
    if "volume" in key:
        return "{:.0f}"
    return "{:.1f}"


def arm_pairs(arms: Sequence[str]) -> list[tuple[str, str]]:
    """Every comparison ``(x, y)`` of two arms, a later arm against an earlier one
    (the dynamic modes against grasp-release first)."""
    return [(arms[j], arms[i]) for i, j in itertools.combinations(range(len(arms)), 2)]


def paired_tests(an: Analysis, keys: Sequence[str]) -> list[dict[str, Any]]:
    """Wilcoxon signed-rank tests of every pair of arms on each measure in ``keys``,
    over the cells both arms ran (seeds averaged within a cell)."""
    out = []
    for key in keys:
        cells = an.cells.get(key)
        if cells is None:
            continue
        for x, y in arm_pairs(an.arms):
            a, b = cells.pairs(x, y)
            if not a:
                continue
            t = st.wilcoxon_paired(a, b)
            out.append({"measure": key, "x": x, "y": y, **t.__dict__})
    return out


def _paired_markdown(tests: list[dict[str, Any]], an: Analysis) -> str:
    if not tests:
        return "(No two modes ran the same cells: nothing to pair.)"
    lines = [
        "| measure | comparison | cells | median difference | lower / equal / higher | W | p |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in tests:
        fmt = _fmt_for(t["measure"])
        med = "-" if not math.isfinite(t["median_diff"]) else _signed(fmt, t["median_diff"])
        w = "-" if t["statistic"] is None else f"{t['statistic']:.0f}"
        lines.append(
            f"| {_measure_label(t['measure'], an)} | {short(t['x'])} - {short(t['y'])} |"
            f" {t['n']} | {med} | {t['wins']} / {t['ties']} / {t['losses']} |"
            f" {w} |"
            f" {st.format_p(t['p'])} |"
        )
    return "\n".join(lines)


def per_object_tests(an: Analysis, key: str) -> dict[str, Any]:
    """Per object, every pair of arms on ``key`` over that object's cells (its initial
    poses), with Holm-adjusted p-values over the whole family (objects x pairs)."""
    cells = an.cells.get(key)
    rows: list[dict[str, Any]] = []
    if cells is not None:
        for obj in cells.objects():
            for x, y in arm_pairs(an.arms):
                a, b = cells.pairs(x, y, obj)
                if a:
                    rows.append(
                        {"object": obj, "x": x, "y": y, **st.wilcoxon_paired(a, b).__dict__}
                    )
    for r, p in zip(rows, st.holm([r["p"] for r in rows]), strict=True):
        r["p_holm"] = p
    return {"measure": key, "tests": rows}


def _per_object_markdown(po: dict[str, Any], an: Analysis) -> str:
    if not po["tests"]:
        return "(Nothing to pair.)"
    pairs = arm_pairs(an.arms)
    head = ["object", *(f"{short(x)} - {short(y)}" for x, y in pairs)]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    fmt = _fmt_for(po["measure"])
    by = {(t["object"], t["x"], t["y"]): t for t in po["tests"]}
    for obj in sorted({t["object"] for t in po["tests"]}):
        cells = [obj]
        for x, y in pairs:
            t = by.get((obj, x, y))
            if t is None:
                cells.append("-")
                continue
            med = "-" if not math.isfinite(t["median_diff"]) else _signed(fmt, t["median_diff"])
            cells.append(f"{med} ({t['wins']}/{t['ties']}/{t['losses']}, p {st.format_p(t['p'])})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def budget_markdown(an: Analysis, unit: str = "norm") -> str:
    """Mean Chamfer after each touch budget per arm, with 95 % intervals over the cells."""
    key = "chamfer_norm@{}" if unit == "norm" else "chamfer_mm@{}"
    fmt = "{:.3f}" if unit == "norm" else "{:.1f}"
    head = ["arm", *(f"after {b}" for b in an.budgets)]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for a in an.arms:
        # a cell with no belief yet at the budget has no value: say how many are left
        # (they are the episodes whose first touches sensed too little, not a random few)
        n_all = len(an.cells["interactions"].of(a)) if "interactions" in an.cells else 0
        cells = []
        for b in an.budgets:
            iv = an.interval(key.format(b), a)
            cells.append(iv.format(fmt) + (f" ({iv.n} of {n_all} cells)" if iv.n < n_all else ""))
        lines.append(f"| {short(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def stopped_before(an: Analysis, b: int) -> dict[str, int]:
    """Per arm, the episodes that ended before ``b`` touches (their final belief stands
    in for the budget's)."""
    out: dict[str, int] = defaultdict(int)
    for r in an.results:
        if len(r.get("per_interaction") or []) < b:
            out[_arm(r)] += 1
    return dict(out)


def level_stats(an: Analysis) -> dict[str, dict[str, dict[str, Any]]]:
    """Per level and arm: episodes, how many reached it within their run, the median
    touches to it (None when half or more never did)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for lv in an.levels:
        per: dict[str, dict[str, Any]] = {}
        for a in an.arms:
            hits = [m.get(lv.key) for m in an.measures if m["arm"] == a]
            reached = sum(h is not None for h in hits)
            per[a] = {
                "episodes": len(hits),
                "reached": reached,
                "reached_pct": round(100.0 * reached / max(len(hits), 1), 1),
                "median_touches": st.median_censored(hits),
            }
        out[lv.key] = per
    return out


def _level_markdown(an: Analysis, ls: dict[str, Any]) -> str:
    head = ["arm", *(f"{lv.label}: reached, median touches" for lv in an.levels)]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for a in an.arms:
        cells = [short(a)]
        for lv in an.levels:
            s = ls[lv.key][a]
            med = s["median_touches"]
            cells.append(
                f"{s['reached']} / {s['episodes']}, {'not reached' if med is None else f'{med:g}'}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _run_seed(r: dict[str, Any]) -> Any:
    return r["trial"].get("run_seed")


def per_seed_markdown(an: Analysis) -> str | None:
    """Mean final Chamfer and interactions per run seed and arm: each seed on its own,
    to show how far one seed's figures are from another's (None with one seed)."""
    seeds = sorted({_run_seed(r) for r in an.results}, key=str)
    if len(seeds) < 2:
        return None
    chamfer = paper_measures(an.agg())[0]
    head = ["run seed", *(f"{short(a)} Chamfer / interactions" for a in an.arms)]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for s in seeds:
        cells = [str(s)]
        for a in an.arms:
            rs = [
                m
                for r, m in zip(an.results, an.measures, strict=True)
                if _run_seed(r) == s and m["arm"] == a
            ]
            ch = [m[chamfer] for m in rs if m.get(chamfer) is not None]
            it = [m["interactions"] for m in rs if m.get("interactions") is not None]
            cells.append(
                (f"{np.mean(ch):.3f}" if ch else "-")
                + " / "
                + (f"{np.mean(it):.1f}" if it else "-")
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def seeds_per_cell(an: Analysis) -> tuple[int, int]:
    """The fewest and the most episodes any cell-arm has (equal in a balanced run)."""
    n: dict[tuple[Any, str], int] = defaultdict(int)
    for m in an.measures:
        n[(m["cell"], m["arm"])] += 1
    return (min(n.values()), max(n.values())) if n else (0, 0)


def empty_touch(row: dict[str, Any]) -> bool | None:
    """Whether a per-touch row sensed nothing: ``contacts`` == 0, or where a row has no
    count (an older schema, another sensor's rows), ``contact`` False; None when the row
    says neither (it does not count either way)."""
    n = row.get("contacts")
    if isinstance(n, (int, float)) and not isinstance(n, bool):
        return n == 0
    c = row.get("contact")
    return (not c) if isinstance(c, bool) else None


def _old_flag_only(row: dict[str, Any]) -> bool:
    """A row that :func:`empty_touch` reads from ``contact`` alone, written before the
    touch fields agreed (no ``approach_status``): then ``contact`` said the approach
    touched anything, so a touch whose taxels read nothing could still say True."""
    n = row.get("contacts")
    has_count = isinstance(n, (int, float)) and not isinstance(n, bool)
    return not has_count and isinstance(row.get("contact"), bool) and "approach_status" not in row


def episode_stats(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per arm: trials, share converged, stop reasons, share of touches that sensed nothing
    (percentages rounded to 0.1).

    ``empty_touch_pct`` is over the touches whose rows say (:func:`empty_touch`); None
    when none does, and then ``empty_touch_why`` says why. ``empty_touch_ci`` is its
    95 % Wilson interval (touches as independent draws, so narrower than a per-cell
    one). ``empty_touch_lower_bound`` is True when some rows said it by an older
    schema's ``contact`` alone (:func:`_old_flag_only`): the share may be higher.
    """
    acc: dict[str, dict[str, Any]] = {}
    for r in results:
        a = acc.setdefault(
            _arm(r),
            {
                "trials": 0,
                "converged": 0,
                "touches": 0,
                "empty": 0,
                "touches_unknown": 0,
                "touches_by_old_flag": 0,
                "trials_without_rows": 0,
                "stop_reasons": {},
            },
        )
        a["trials"] += 1
        a["converged"] += bool(r.get("converged"))
        reason = str(r.get("stop_reason", "?")).split(" (")[0]
        a["stop_reasons"][reason] = a["stop_reasons"].get(reason, 0) + 1
        rows = r.get("per_interaction") or []
        a["trials_without_rows"] += not rows
        for x in rows:
            x = x if isinstance(x, dict) else {}
            e = empty_touch(x)
            a["touches"] += 1
            a["touches_unknown"] += e is None
            a["touches_by_old_flag"] += _old_flag_only(x)
            a["empty"] += bool(e)
    for a in acc.values():
        a["converged_pct"] = round(100.0 * a["converged"] / max(a["trials"], 1), 1)
        known = a["touches"] - a["touches_unknown"]
        a["touches_known"] = known
        a["empty_touch_pct"] = round(100.0 * a["empty"] / known, 1) if known else None
        a["empty_touch_ci"] = list(_wilson(a["empty"], known)) if known else None
        a["empty_touch_lower_bound"] = bool(a["touches_by_old_flag"])
        a["empty_touch_why"] = None
        if not known:
            a["empty_touch_why"] = (
                "the results have no per-touch rows (`per_interaction`)"
                if not a["touches"]
                else "no per-touch row records `contacts` or `contact`"
            )
    return acc


def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a share ``k / n``, in percent (rounded to 0.1)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return round(100.0 * max(centre - half, 0.0), 1), round(100.0 * min(centre + half, 1.0), 1)


def _empty_cell(e: dict[str, Any]) -> str:
    """An arm's empty-touch share as the table shows it."""
    if e["empty_touch_pct"] is None:
        return "not known"
    at_least = "at least " if e["empty_touch_lower_bound"] else ""
    return f"{at_least}{e['empty_touch_pct']:.0f} % ({e['empty']} of {e['touches_known']})"


def empty_touch_lines(stats_: dict[str, dict[str, Any]], arms: Sequence[str]) -> list[str]:
    """Sentences saying why an arm's empty-touch share is not known (one for the arms
    that share a reason), which touches it leaves out, and where it is a lower bound."""
    lines = []
    groups: dict[str, list[str]] = {}
    for a in arms:
        e = stats_[a]
        if e["empty_touch_why"]:
            groups.setdefault(e["empty_touch_why"], []).append(short(a))
    for reason, which in groups.items():
        lines.append(f"Touches that sensed nothing: not known for {', '.join(which)}: {reason}.")
    for a in arms:
        e = stats_[a]
        if e["empty_touch_why"]:
            continue
        parts = []
        if e["touches_unknown"]:
            parts.append(
                f"{e['touches_unknown']} touch rows that record neither `contacts` nor `contact`"
            )
        if e["trials_without_rows"]:
            parts.append(f"{e['trials_without_rows']} trials without per-touch rows")
        if parts:
            lines.append(
                f"Touches that sensed nothing, {short(a)}: over the {e['touches_known']}"
                " touches that say, leaving out " + " and ".join(parts) + "."
            )
    old = [short(a) for a in arms if stats_[a]["empty_touch_lower_bound"]]
    if old:
        lines.append(
            f"For {', '.join(old)} some touches say it by `contact` alone, in an older"
            " schema where it meant the approach touched anything: a touch whose taxels"
            " read nothing could say True, so the share is a lower bound."
        )
    return lines


def empty_touch_figure(
    stats_: dict[str, dict[str, Any]], arms: Sequence[str], out: Path, title: str = ""
) -> Path | None:
    """The share of touches that sensed nothing per arm (bars, 95 % Wilson intervals,
    ``k / n`` above each), as ``fig_empty_touches.png``; None when no arm's is known."""
    known = [a for a in arms if stats_[a]["empty_touch_pct"] is not None]
    if not known:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = dict(zip(arms, arm_colours(arms), strict=True))
    pct = [stats_[a]["empty_touch_pct"] for a in known]
    ci = [stats_[a]["empty_touch_ci"] for a in known]
    lo_hi = np.array(ci, np.float64)  # (arms, 2)
    err = np.stack([np.asarray(pct) - lo_hi[:, 0], lo_hi[:, 1] - np.asarray(pct)])
    fig, ax = plt.subplots(figsize=(5, 3.8))
    ax.bar(
        [short(a) for a in known],
        pct,
        yerr=np.clip(err, 0, None),
        capsize=5,
        color=[colours[a] for a in known],
    )
    for i, a in enumerate(known):
        e = stats_[a]
        ax.annotate(
            ("\u2265 " if e["empty_touch_lower_bound"] else "")
            + f"{e['empty_touch_pct']:.0f} % ({e['empty']} / {e['touches_known']})",
            (i, ci[i][1]),
            textcoords="offset points",
            xytext=(0, 4),
            ha="center",
            fontsize=8,
        )
    ax.set_ylabel("touches that sensed nothing (%)")
    ax.set_ylim(0, max(max(hi for _, hi in ci) * 1.2, 5.0))
    note = "share of all touches, 95 % Wilson interval"
    missing = [short(a) for a in arms if a not in known]
    if missing:
        note += f"; not known: {', '.join(missing)}"
    if any(stats_[a]["empty_touch_lower_bound"] for a in known):
        note += "; \u2265: a lower bound (older rows)"
    ax.set_title(f"{title}\n{note}" if title else note, fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    p = out / "fig_empty_touches.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]


def arm_colours(arms: Sequence[str]) -> list[str]:
    """One colour per arm, the same for a mode in every figure and report (GR blue, FG
    orange, PR green, as in Fig. 6), other arms the next free colours."""
    fixed = {m: _COLOURS[i] for i, m in enumerate(SHORT)}
    free = iter(c for c in _COLOURS if c not in {fixed.get(a) for a in arms})
    return [fixed.get(a) or next(free, "tab:gray") for a in arms]


def _yerr(ivs: list[st.Interval]) -> np.ndarray:
    """Asymmetric error bars from intervals (0 where a bar has none)."""
    lo = [iv.value - iv.lo if iv.lo is not None else 0.0 for iv in ivs]
    hi = [iv.hi - iv.value if iv.hi is not None else 0.0 for iv in ivs]
    return np.nan_to_num(np.array([lo, hi]))


def figures(an: Analysis, out: Path, title: str = "") -> list[Path]:
    """Fig. 6 (a)-(d) and the touches-to-level curves of one experiment, as PNGs.

    (a)-(c): the mean over cells per arm, error bars its 95 % bootstrap interval; (d):
    mean Chamfer after each touch (an episode that stopped keeps its last belief) with
    a 95 % band; the level figure: the share of episodes whose belief has reached each
    accuracy level by each touch.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    arms = an.arms
    colours = arm_colours(arms)
    volume = paper_measures(an.agg())[1]
    n_cells = len({m["cell"] for m in an.measures})
    note = f"mean over {n_cells} object x pose cells, 95 % bootstrap CI"
    for key, label, name in (
        ("chamfer_mm", "final Chamfer distance (mm)", "fig6a_chamfer"),
        ("interactions", "interactions to converge", "fig6b_interactions"),
        (
            volume,
            "accumulated contact volume /\ninteractions (mm$^3$)"
            if volume == "cloud_volume_mm3"
            else "contact volume per interaction (mm$^3$)",
            "fig6c_contact_volume",
        ),
    ):
        ivs = [an.interval(key, a) for a in arms]
        fig, ax = plt.subplots(figsize=(5, 3.8))
        ax.bar(
            [short(a) for a in arms],
            [iv.value if math.isfinite(iv.value) else 0.0 for iv in ivs],
            yerr=_yerr(ivs),
            capsize=5,
            color=colours,
        )
        for i, iv in enumerate(ivs):
            if math.isfinite(iv.value):
                ax.annotate(
                    _fmt_for(key).format(iv.value),
                    (i, iv.hi if iv.hi is not None else iv.value),
                    textcoords="offset points",
                    xytext=(0, 4),
                    ha="center",
                    fontsize=8,
                )
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.margins(y=0.12)
        ax.set_title(f"{title}\n{note}" if title else note, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        p = out / f"{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)

    # (d) Chamfer after each touch
    n_max = max((len(r.get("per_interaction") or []) for r in an.results), default=0)
    fig, ax = plt.subplots(figsize=(6, 4))
    for a, colour in zip(arms, colours, strict=True):
        rows = [
            (_cell(r), _series(r.get("per_interaction") or [], "chamfer_mm"))
            for r in an.results
            if _arm(r) == a
        ]
        xs, mean, lo, hi = [], [], [], []
        for b in range(1, n_max + 1):
            cm = st.cell_means((c, a, _at_budget(s, b)) for c, s in rows)
            iv = st.bootstrap_mean([d[a] for d in cm.values()], n_boot=2000)
            if math.isfinite(iv.value):
                xs.append(b)
                mean.append(iv.value)
                lo.append(iv.lo if iv.lo is not None else iv.value)
                hi.append(iv.hi if iv.hi is not None else iv.value)
        if xs:
            ax.plot(xs, mean, "o-", ms=3, color=colour, label=short(a))
            ax.fill_between(xs, lo, hi, color=colour, alpha=0.15, linewidth=0)
    ax.set_xlabel("touches")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("Chamfer distance (mm)")
    ax.set_ylim(bottom=0)
    ax.set_xlim(0.5, max(n_max, 1) + 0.5)
    ax.set_title(
        (f"{title}\n" if title else "")
        + "mean, 95 % band; a stopped episode keeps its last belief",
        fontsize=8,
    )
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out / "fig6d_convergence.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    # touches to reach each level: share of episodes there by each touch
    if an.levels and n_max:
        fig, axes = plt.subplots(
            1, len(an.levels), figsize=(3.4 * len(an.levels) + 0.6, 3.6), sharey=True, squeeze=False
        )
        for ax, lv in zip(axes[0], an.levels, strict=True):
            for a, colour in zip(arms, colours, strict=True):
                hits = [m.get(lv.key) for m in an.measures if m["arm"] == a]
                if not hits:
                    continue
                xs = np.arange(0, n_max + 1)
                share = [
                    100.0 * sum(h is not None and h <= x for h in hits) / len(hits) for x in xs
                ]
                ax.step(xs, share, where="post", color=colour, label=short(a))
            ax.set_title(lv.label.replace("<=", "\u2264"), fontsize=9)
            ax.set_xlabel("touches")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylim(0, 102)
            ax.set_xlim(0, n_max + 0.5)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel("episodes at the level (%)")
        axes[0][-1].legend(loc="lower right")
        if title:
            fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        p = out / "fig_touches_to_level.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


#: What names an experiment besides its sensor model: results that differ in any of
#: these are not repeated measures of one another.
#: ``robot_arm`` is the arm model (:func:`~tactilekit.bench.store.arm_of`: None floating,
#: the UR5e where a result does not say).
EXPERIMENT_FIELDS = ("completer", "planner", "gripper", "max_interactions", "arm", "robot_arm")


def _experiment_key(r: dict[str, Any]) -> tuple[str, tuple[Any, ...]]:
    t = r.get("trial") if isinstance(r.get("trial"), dict) else {}
    cfg = r.get("config") if isinstance(r.get("config"), dict) else {}
    return sensor_id(sensor_of(r)), (
        t.get("completer"),
        t.get("planner"),
        t.get("gripper"),
        cfg.get("max_interactions"),
        cfg.get("arm"),
        arm_of(r),
    )


def _failed_experiment(
    r: dict[str, Any], groups: dict[tuple[str, tuple[Any, ...]], list[dict[str, Any]]]
) -> tuple[str, tuple[Any, ...]]:
    """The experiment a failed result belongs to. A trial that failed before its episode
    wrote a config has no interaction cap or arm setting of its own: it joins the one
    experiment of finished results that it matches on everything else it records."""
    key = _experiment_key(r)
    if isinstance(r.get("config"), dict):
        return key
    known = [i for i, f in enumerate(EXPERIMENT_FIELDS) if f not in ("max_interactions", "arm")]
    like = [k for k in groups if k[0] == key[0] and all(k[1][i] == key[1][i] for i in known)]
    return like[0] if len(like) == 1 else key


@dataclass
class Experiment:
    """The results of one sensor model and one setting of :data:`EXPERIMENT_FIELDS`."""

    label: str
    sensor: dict[str, Any]
    settings: dict[str, Any]
    results: list[dict[str, Any]]
    failed: int = 0
    duplicates: int = 0

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9]+", "-", self.label).strip("-").lower() or "experiment"


def split_experiments(results: list[dict[str, Any]]) -> list[Experiment]:
    """``results`` grouped into experiments: one per sensor model (and per completer,
    planner, gripper, interaction cap, arm/floating and arm model where those differ), in order of
    first appearance.

    Within one, a trial (:func:`~tactilekit.bench.store.trial_identity`) counts once:
    a second finished result of it (a store concatenated from two copies) is counted
    in ``duplicates`` and left out. Failed results are counted, not analysed, unless a
    resumed run finished the same trial (then the failure is left out); one that failed
    before writing its config joins the experiment it otherwise matches.
    """
    results = [
        r
        for r in results
        if isinstance(r.get("trial"), dict) and "object" in r["trial"] and "mode" in r["trial"]
    ]
    # A failed trial that a resumed run then finished is superseded, not a failure.
    finished = {trial_identity(r) for r in results if r.get("status") == "ok"}
    results = [r for r in results if r.get("status") == "ok" or trial_identity(r) not in finished]
    groups: dict[tuple[str, tuple[Any, ...]], list[dict[str, Any]]] = {}
    for r in results:
        if r.get("status") == "ok":
            groups.setdefault(_experiment_key(r), []).append(r)
    for r in results:
        if r.get("status") != "ok":
            groups.setdefault(_failed_experiment(r, groups), []).append(r)
    names: dict[str, set[str]] = defaultdict(set)
    for sid, _ in groups:
        names[str(sensor_of_id(sid).get("name", "?"))].add(sid)
    varying = [i for i, _ in enumerate(EXPERIMENT_FIELDS) if len({k[1][i] for k in groups}) > 1]
    out = []
    for (sid, rest), rs in groups.items():
        sensor = sensor_of_id(sid)
        name = str(sensor.get("name", "?"))
        label = f"sensor model {name}"
        if len(names[name]) > 1:  # two models of one name: tell them apart
            label += f" #{hashlib.sha256(sid.encode()).hexdigest()[:6]}"
        for i in varying:
            label += f", {EXPERIMENT_FIELDS[i]} {rest[i]}"
        seen: set[tuple[str, Any, str]] = set()
        ok, failed, dup = [], 0, 0
        for r in rs:
            if r.get("status") != "ok":
                failed += 1
                continue
            ident = trial_identity(r)
            if ident in seen:
                dup += 1
                continue
            seen.add(ident)
            ok.append(r)
        out.append(
            Experiment(
                label, sensor, dict(zip(EXPERIMENT_FIELDS, rest, strict=True)), ok, failed, dup
            )
        )
    return out


def sensor_of_id(sid: str) -> dict[str, Any]:
    import json

    return json.loads(sid)


def _sensor_line(sensor: dict[str, Any]) -> str:
    from ..sensor_model import SensorModel

    try:
        ideal = SensorModel.resolve("ideal").as_dict()
    except InputError:
        ideal = {}
    diff = {k: v for k, v in sensor.items() if k != "name" and ideal.get(k) != v}
    if not diff:
        return "exact sensing"

    def show(k: str, v: Any) -> str:
        unit = _SENSOR_UNITS.get(k)
        if not isinstance(v, int | float) or isinstance(v, bool):
            return f"{k} {v}"
        if unit == "m":
            return f"{k} {1000 * v:.3g} mm"
        if unit == "rad":
            return f"{k} {math.degrees(v):.3g} deg"
        return f"{k} {v:.3g}" + (f" {unit}" if unit else "")

    return ", ".join(show(k, v) for k, v in diff.items())


#: Units of the sensor model's parameters (SensorModel's docstring), for the report's line.
_SENSOR_UNITS = {
    "position_noise": "m",
    "pose_error_position": "m",
    "pose_error_rotation": "rad",
    "latency": "s",
    "fit_radius": "m",
    "reaim_shift": "m",
    "reaim_angle": "rad",
}


def _seeds_line(an: Analysis, lo: int, hi: int) -> str:
    seeds = sorted({_run_seed(r) for r in an.results if _run_seed(r) is not None})
    n = str(lo) if lo == hi else f"{lo}-{hi}"
    out = f"{n} seed{'' if n == '1' else 's'} per cell"
    if seeds:
        out += f" (run seed{'' if len(seeds) == 1 else 's'} {', '.join(map(str, seeds))})"
    if lo != hi:
        out += ", unbalanced: a cell with fewer seeds weighs as much as the others"
    return out


def _section(
    exp: Experiment, an: Analysis, fig_dir: Path, heading: bool
) -> tuple[list[str], dict[str, Any]]:
    """The markdown of one experiment and the numbers it shows."""
    agg = an.agg()
    table = table_markdown(agg, an.arms)
    head = headline(agg)
    hiv = headline_intervals(an)
    # The figure beside an interval is the interval's own statistic, over the cells with
    # every mode: with modes missing from some cells, the means over each mode's own
    # cells would compare different objects and can fall outside the interval.
    for key, iv in hiv.items():
        if iv is not None and math.isfinite(iv.value):
            head[key] = iv.value
    lo, hi = seeds_per_cell(an)
    cells = len({m["cell"] for m in an.measures})
    title = exp.label if heading else ""
    pics = figures(an, fig_dir, title) if an.results else []
    md: list[str] = []
    if heading:
        md += [f"## {exp.label[0].upper()}{exp.label[1:]}", ""]
    md += [
        f"Sensor model `{exp.sensor.get('name', '?')}`: {_sensor_line(exp.sensor)}"
        + (
            ""
            if any(isinstance(r.get("sensor_model"), dict) for r in an.results)
            else " (not recorded in these results: they predate sensor models)"
        )
        + f". {len(an.results)} finished trials over {cells} object x pose cells,"
        f" {_seeds_line(an, lo, hi)}; {exp.failed} failed"
        + (f", {exp.duplicates} duplicate result(s) left out" if exp.duplicates else "")
        + ".",
        "",
        "Table I, means over the initial poses (a pose's seeds averaged first; best per"
        " object in bold):",
        "",
        table,
        "",
    ]
    rows = []
    for name, label, paper in (
        (
            "fewer_interactions",
            f"fewer interactions, dynamic modes vs {short(defaults.BASELINE_MODE)}",
            "fewer_interactions_pct",
        ),
        (
            "accuracy_improvement",
            "accuracy improvement (final Chamfer)",
            "accuracy_improvement_pct",
        ),
    ):
        iv_p, iv_r = hiv.get(name + "_paper_pct"), hiv.get(name + "_pct")
        rows.append(
            f"| {label} | {_pct(head[name + '_paper_pct'])} | {_pct_ci(iv_p)} |"
            f" {PAPER[paper]} % | {_pct(head[name + '_pct'])} | {_pct_ci(iv_r)} |"
        )
    n_head = next((iv.n for iv in hiv.values() if iv is not None), 0)
    md += [
        "| headline | this run, paper's formula GR/x - 1 | 95 % CI | paper |"
        " this run, 1 - x/GR | 95 % CI |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"Intervals: percentile bootstrap over the {n_head} cells with every mode (a resample"
        " keeps a cell's modes together), 10 000 resamples, fixed seed.",
        "",
    ]
    chamfer_key, volume_key = paper_measures(agg)
    md += [
        "Beside the paper's Table I (real robot), means with 95 % bootstrap intervals over"
        " the object's initial poses (the mean row: over all cells). Chamfer here is "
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
        + ".",
        "",
        beside_paper_intervals(an),
        "",
    ]
    md += [
        "### Speed without the stopping rule",
        "",
        "Normalised Chamfer"
        + (" (dense)" if an.norm_key == "chamfer_dense_norm" else "")
        + " after a fixed number of touches, mean [95 % CI] over the cells; an episode"
        " that stopped earlier (converged, or no plan) keeps its last belief, one with no"
        " belief yet (too little sensed) has no value, and then the cells left are counted:",
        "",
        budget_markdown(an, "norm"),
        "",
        "The same in mm:",
        "",
        budget_markdown(an, "mm"),
        "",
    ]
    early = {b: stopped_before(an, b) for b in an.budgets}
    notes = [
        f"after {b}: " + ", ".join(f"{short(a)} {n}" for a, n in sorted(e.items()))
        for b, e in early.items()
        if e
    ]
    if notes:
        md += ["Episodes that had stopped before the budget: " + "; ".join(notes) + ".", ""]
    ls = level_stats(an)
    md += [
        "Touches to reach an accuracy level: episodes whose belief got there within their"
        " run, and the median first touch at the level (an episode that never got there"
        " counts as later than any; 'not reached' when half or more never did):",
        "",
        _level_markdown(an, ls),
        "",
    ]
    keys = [
        "chamfer_mm",
        chamfer_key,
        "interactions",
        volume_key,
        *(f"chamfer_norm@{b}" for b in an.budgets),
        *(lv.key + "_censored" for lv in an.levels),
    ]
    tests = paired_tests(an, keys)
    po = per_object_tests(an, chamfer_key)
    md += [
        "### Paired comparisons",
        "",
        "Wilcoxon signed-rank tests (two-sided, scipy; zero differences dropped) of each"
        " pair of modes over the cells both ran, a cell's seeds averaged: the difference is"
        " the first mode's minus the second's, and 'lower / equal / higher' counts the"
        " cells where the first is lower, equal or higher. Touches to a level count an"
        " episode that never got there as one past the cap. p is not adjusted for the"
        " number of tests in this table.",
        "",
        _paired_markdown(tests, an),
        "",
        f"Per object ({_measure_label(chamfer_key, an)}): median difference (cells lower /"
        " equal / higher, unadjusted p). With 5 initial poses the smallest two-sided p a"
        " signed-rank test can give is 0.0625, and these are many tests (the Holm-adjusted"
        " p-values are in the JSON output): per object the table shows the direction, the"
        " tests over all cells above the evidence.",
        "",
        _per_object_markdown(po, an),
        "",
    ]
    seed_table = per_seed_markdown(an)
    if seed_table:
        md += [
            "Per run seed (each seed on its own, not pooled: final "
            + ("dense " if chamfer_key == "chamfer_dense_norm" else "")
            + "normalised Chamfer / interactions):",
            "",
            seed_table,
            "",
        ]
    stats_ = episode_stats(an.results)
    md += [
        "| arm | trials | converged | stop reasons | touches that sensed nothing |",
        "|---|---|---|---|---|",
    ]
    for a in an.arms:
        e = stats_[a]
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(e["stop_reasons"].items()))
        md.append(
            f"| {short(a)} | {e['trials']} | {e['converged_pct']:.0f} % | {reasons} |"
            f" {_empty_cell(e)} |"
        )
    md.append("")
    why = empty_touch_lines(stats_, an.arms)
    if why:
        md += [" ".join(why), ""]
    if an.results:
        fig = empty_touch_figure(stats_, an.arms, fig_dir, title)
        if fig is not None:
            pics.append(fig)
    if pics:
        md += [
            "Figures: " + ", ".join(f"[{p.name}]({_rel(p, fig_dir, heading)})" for p in pics) + ".",
            "",
        ]
    data = {
        "label": exp.label,
        "sensor_model": exp.sensor,
        "settings": exp.settings,
        "trials": len(an.results),
        "failed": exp.failed,
        "duplicates": exp.duplicates,
        "cells": cells,
        "seeds_per_cell": [lo, hi],
        "table": table,
        "headline": head,
        "headline_ci": {k: None if v is None else [v.lo, v.hi] for k, v in hiv.items()},
        "means": {
            key: {a: _iv_dict(an.interval(key, a)) for a in an.arms}
            for key in [
                "chamfer_mm",
                chamfer_key,
                "interactions",
                volume_key,
                *(f"chamfer_norm@{b}" for b in an.budgets),
                *(f"chamfer_mm@{b}" for b in an.budgets),
            ]
            if key in an.cells
        },
        "levels": ls,
        "paired": tests,
        "per_object": po,
        "episodes": stats_,
        "figures": [str(p) for p in pics],
    }
    return md, data


def _rel(p: Path, fig_dir: Path, nested: bool) -> str:
    return f"{fig_dir.name}/{p.name}" if nested else p.name


def _iv_dict(iv: st.Interval) -> dict[str, Any]:
    return {
        "mean": iv.value if math.isfinite(iv.value) else None,
        "lo": iv.lo,
        "hi": iv.hi,
        "n": iv.n,
    }


def report(
    results_path: str | Path,
    out: str | Path,
    budgets: Sequence[int] = BUDGETS,
    levels: Sequence[str | Level] | str = LEVELS,
) -> dict[str, Any]:
    """Write report.md and the figures into ``out``; returns the numbers shown.

    One section per experiment (:func:`split_experiments`); with several, each one's
    figures go into a folder of its own under ``out``.

    Raises
    ------
    InputError
      A store that holds no result at all (empty, every line corrupt, or not a results
      file), or a bad budget or level.
    """
    budgets = parse_budgets(budgets)
    lv = parse_levels(levels)
    store = read_store(results_path)
    experiments = split_experiments(store.results)
    if not experiments:
        if store.results:
            what = f"none of its {len(store.results)} line(s) is a benchmark trial"
        elif store.corrupt_lines:
            what = f"all {len(store.corrupt_lines)} non-empty line(s) are corrupt"
        else:
            what = "it holds no results"
        if store.other_version:
            what += f" ({store.other_version} of another schema version)"
        raise InputError(f"nothing to report in {results_path}: {what}")
    out = output_dir(out, "report folder")
    several = len(experiments) > 1
    n_ok = sum(len(e.results) for e in experiments)
    n_failed = sum(e.failed for e in experiments)
    md = [
        "# Benchmark report",
        "",
        f"{n_ok} finished trials ({n_failed} failed, {len(store.corrupt_lines)} corrupt"
        f" lines skipped"
        + (f", {store.other_version} of another schema version" if store.other_version else "")
        + ")"
        + (
            f" in {len(experiments)} experiments, reported apart and never averaged"
            " together: " + "; ".join(e.label for e in experiments) + "."
            if several
            else "."
        ),
        "",
    ]
    sections = []
    for exp in experiments:
        if not exp.results:
            md += (
                [f"## {exp.label}: no finished trial ({exp.failed} failed)", ""] if several else []
            )
            sections.append({"label": exp.label, "trials": 0, "failed": exp.failed})
            continue
        an = analyse(exp.results, budgets, lv)
        fig_dir = out / exp.slug if several else out
        part, data = _section(exp, an, fig_dir, several)
        md += part
        sections.append(data)
    ok = [r for e in experiments for r in e.results]
    tm = timing(ok)
    if tm["trial_s"]:
        t = tm["trial_s"]
        md += [
            f"Time per trial: median {t['median']:.1f} s, mean {t['mean']:.1f} s, max"
            f" {t['max']:.1f} s; {tm['trial_total_s'] / 60:.1f} min of trial time in all.",
        ]
    if tm["decision_s"]:
        md += ["", "| decision step part | median | p95 | max |", "|---|---|---|---|"]
        for p, v in [*tm["parts_s"].items(), ("**decision step**", tm["decision_s"])]:
            md.append(f"| {p} | {v['median']:.2f} s | {v['p95']:.2f} s | {v['max']:.2f} s |")
    md.append("")
    (out / "report.md").write_text("\n".join(md) + "\n")
    done = [s for s in sections if s.get("trials")]
    times = [r["wall_time_s"] for r in ok if "wall_time_s" in r]
    return {
        "trials": n_ok,
        "failed": n_failed,
        "corrupt_lines": store.corrupt_lines,
        "other_version": store.other_version,
        "experiments": sections,
        # one experiment: its table and headline; several: each is in "experiments"
        "table": done[0]["table"]
        if len(done) == 1
        else "\n\n".join(f"{s['label']}:\n\n{s['table']}" for s in done),
        "headline": done[0]["headline"] if len(done) == 1 else None,
        "figures": [f for s in done for f in s["figures"]],
        "report": str(out / "report.md"),
        "median_trial_s": float(np.median(times)) if times else None,
        "episodes": done[0]["episodes"] if len(done) == 1 else None,
        "timing": tm,
    }


def format_pct(v: float | None) -> str:
    """A headline percentage as shown: whole percent (``'7 %'``), ``'-'`` when absent."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.0f} %"


def _pct_ci(iv: st.Interval | None) -> str:
    if iv is None or iv.lo is None or iv.hi is None:
        return "-"
    return f"[{iv.lo:.0f}, {iv.hi:.0f}] %"


_pct = format_pct
