"""Completers and their settings side by side on dataset splits: per-family Chamfer.

Each arm is a completer plugin with options, ``name[:key=value,...]`` (values parsed as
JSON when they can be, else kept as strings), e.g. ``superquadric``, ``gpis`` or
``spvd:checkpoint=runs/train-broad/model.safetensors,prior=none``. Every arm sees the
same samples (``tactilekit.evaluation.sample_order``: spread over records and
truncation levels) and the same seed. For each dataset it prints, per arm, the mean
Chamfer (mm) over all samples, at truncation >= 50 %, per category (a broad dataset's
families, the held-out models), the F-score at 5 mm and its recall (the fraction of the
true surface within 5 mm of the belief: what piling points onto the contacts does not
raise), the median completion time (with
``--contacts`` the mean distance from the contacts to the belief's mesh, and the piling:
how much more densely the belief covers the measured patches than the true surface
does, 1 for an even cover), and
each arm's Chamfer as a ratio to the first arm's (compared within one run).

    OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_completers.py \\
        --data data/primitives --data data/broad --data data/heldout --limit 48 \\
        superquadric gpis spvd "spvd:prior=none"
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch: avoids 10x stalls

import argparse
import json
import sys

import numpy as np
from _common import parse_arm

from tactilekit.data import TactileDataset
from tactilekit.evaluation import evaluate_completer
from tactilekit.plugins import create


def summarise(rows: list[dict]) -> dict:
    """Means over all samples, the sparse end (truncation >= 50 %) and each category."""

    def mean(rs, key):
        return float(np.mean([r[key] for r in rs])) if rs else float("nan")

    sparse = [r for r in rows if r["truncation"] >= 0.5]
    cats = sorted({r["category"] for r in rows})
    return {
        "n": len(rows),
        "chamfer_mm": mean(rows, "chamfer_mm"),
        "chamfer_sparse_mm": mean(sparse, "chamfer_mm"),
        "fscore": mean(rows, "fscore"),
        "recall": mean(rows, "recall"),
        "time_s": float(np.median([r["time_s"] for r in rows])) if rows else float("nan"),
        "contact_mesh_mm": mean(rows, "contact_mesh_mm")
        if rows and "contact_mesh_mm" in rows[0]
        else None,
        "piling": float(np.nanmean([r["piling"] for r in rows]))
        if rows and "piling" in rows[0]
        else None,
        "per_category": {
            c: mean([r for r in rows if r["category"] == c], "chamfer_mm") for c in cats
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arms", nargs="+", help="name[:key=value,...], the first is the reference")
    ap.add_argument("--data", action="append", required=True, help="dataset dir, repeatable")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=48, help="samples per dataset")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument(
        "--contacts", action="store_true", help="also the contacts' distance to the belief mesh"
    )
    args = ap.parse_args()

    arms = [(a, *parse_arm(a)) for a in args.arms]
    out: dict = {}
    for data in args.data:
        ds = TactileDataset(data, args.split)
        out[data] = {}
        for label, name, options in arms:
            completer = create("completer", name, **options)
            skipped: list = []
            rows = evaluate_completer(
                completer,
                ds,
                rng=np.random.default_rng(args.seed),
                limit=args.limit,
                skipped=skipped,
                contacts_to_mesh=args.contacts,
            )
            out[data][label] = {**summarise(rows), "skipped": len(skipped)}
            print(f"{data} {label}: {out[data][label]['chamfer_mm']:.2f} mm", file=sys.stderr)
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for data, res in out.items():
        ref = res[arms[0][0]]["chamfer_mm"]
        cats = sorted({c for r in res.values() for c in r["per_category"]})
        print(f"\n{data} ({args.split}, {next(iter(res.values()))['n']} samples)")
        print(
            "| arm | Chamfer mm | x first | trunc >= 50 % | F@5mm | recall@5mm | time s"
            + " | contacts mm | piling | "
            + " | ".join(cats)
            + " |"
        )
        print("|---" * (9 + len(cats)) + "|")
        for label, r in res.items():
            cells = [f"{r['per_category'].get(c, float('nan')):.2f}" for c in cats]
            to_mesh = "-" if r["contact_mesh_mm"] is None else f"{r['contact_mesh_mm']:.2f}"
            piled = "-" if r["piling"] is None else f"{r['piling']:.2f}"
            print(
                f"| {label} | {r['chamfer_mm']:.2f} | {r['chamfer_mm'] / ref:.2f} |"
                f" {r['chamfer_sparse_mm']:.2f} | {r['fscore']:.3f} | {r['recall']:.3f} |"
                f" {r['time_s']:.2f} |"
                f" {to_mesh} | {piled} | " + " | ".join(cells) + " |"
            )


if __name__ == "__main__":
    main()
