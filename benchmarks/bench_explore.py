"""The decision step of exploration (completion + candidates + IK + planning), broken down.

Runs one episode (default: ball-small, palm-rolling, spvd, ompl, UR5e) and prints the
median time of each part per interaction, the total decision time against its target
(<= 5 s per interaction, aim <= 2 s), and the Chamfer progression.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_explore.py [--object box-small]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import json

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="ball-small")
    ap.add_argument("--mode", default="palm-rolling")
    ap.add_argument("--completer", default="spvd")
    ap.add_argument("--planner", default="ompl")
    ap.add_argument("--max-interactions", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from tactilekit.explore.episode import ExploreConfig
    from tactilekit.explore.run import EpisodeSpec, run_episode

    spec = EpisodeSpec(
        object=args.object,
        mode=args.mode,
        completer=args.completer,
        planner=args.planner,
        seed=args.seed,
    )
    res, _ = run_episode(spec, ExploreConfig(max_interactions=args.max_interactions))
    rows = res.interactions
    parts = (
        "time_completion_s",
        "time_candidates_s",
        "time_ik_s",
        "time_validity_s",
        "time_planning_s",
    )
    med = {
        p: float(np.median([r[p] for r in rows if p in r]))
        for p in parts
        if any(p in r for r in rows)
    }
    decision = [r["time_completion_s"] + r["decision_s"] for r in rows if "decision_s" in r]
    out = {
        "object": args.object,
        "mode": args.mode,
        "interactions": res.n_interactions,
        "stop_reason": res.stop_reason,
        "median_s": med,
        "decision_median_s": float(np.median(decision)) if decision else None,
        "decision_max_s": float(np.max(decision)) if decision else None,
        "chamfer_mm": [r.get("chamfer_mm") for r in rows],
        "planned_per_decision": float(np.mean([r["planned"] for r in rows if "planned" in r]))
        if any("planned" in r for r in rows)
        else None,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.object} {args.mode}: {res.n_interactions} interactions, {res.stop_reason}")
    for p, v in med.items():
        print(f"  {p[5:-2]:<12} {v:6.2f} s (median per interaction)")
    if decision:
        print(
            f"  decision step {out['decision_median_s']:.2f} s median,"
            f" {out['decision_max_s']:.2f} s max (target <= 5 s, aim <= 2 s)"
        )
    print("  chamfer (mm): " + " ".join(f"{c:.1f}" for c in out["chamfer_mm"] if c is not None))


if __name__ == "__main__":
    main()
