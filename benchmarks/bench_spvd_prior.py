"""Where the diffusion should start: pure noise, or a prior completer's fit (SDEdit).

On the test split of a ``tactilekit generate`` dataset, the mean Chamfer distance (mm)
overall and at the sparse end (truncation >= 50 %), and the time per completion, for:

- the prior alone (``superquadric`` by default);
- spvd from pure noise at T (the paper's sampler) with ``--noise-steps`` DDIM steps
  (0 leaves it out);
- spvd from the prior noised to each ``--prior-t`` step, with ``--prior-steps`` steps.

The samples spread over the records and all truncation levels, as ``eval-completion
--limit`` does. Every arm sees the same clouds and the same seed.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_spvd_prior.py \\
        --data data/primitives --limit 40 --prior-t 100 200 300 500
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch: avoids 10x stalls

import argparse
import json
import time

import numpy as np

from tactilekit.data import TactileDataset
from tactilekit.evaluation import sample_order
from tactilekit.geometry.metrics import chamfer_distance
from tactilekit.plugins import create


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/primitives")
    ap.add_argument("--limit", type=int, default=40)
    ap.add_argument("--prior", default="superquadric")
    ap.add_argument("--prior-t", type=int, nargs="+", default=[100, 200, 300, 500])
    ap.add_argument("--prior-steps", type=int, default=10)
    ap.add_argument("--noise-steps", type=int, default=20)
    ap.add_argument("--checkpoint", help="spvd weights (default: the shipped ones)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    ds = TactileDataset(args.data, split="test")
    arms = {args.prior: create("completer", args.prior)}
    ck = {"checkpoint": args.checkpoint} if args.checkpoint else {}
    if args.noise_steps > 0:
        arms[f"spvd noise@T {args.noise_steps} steps"] = create(
            "completer", "spvd", prior="none", steps=args.noise_steps, **ck
        )
    for t in args.prior_t:
        arms[f"spvd {args.prior}@{t} {args.prior_steps} steps"] = create(
            "completer", "spvd", prior=args.prior, prior_t=t, steps=args.prior_steps, **ck
        )
    chamfer: dict[str, list[float]] = {a: [] for a in arms}
    seconds: dict[str, list[float]] = {a: [] for a in arms}
    trunc = []
    for i in sample_order(ds, args.limit):
        cloud, rec, level = ds.sample(int(i))
        gt = np.asarray(rec.gt_points, np.float64)
        trunc.append(level)
        for name, c in arms.items():
            t0 = time.perf_counter()
            b = c.complete(cloud, n_points=2048, rng=np.random.default_rng(0))
            seconds[name].append(time.perf_counter() - t0)
            chamfer[name].append(1000.0 * chamfer_distance(b.points, gt))
    trunc = np.asarray(trunc)
    rows = []
    for name in arms:
        ch = np.asarray(chamfer[name])
        rows.append(
            {
                "arm": name,
                "chamfer_mm": float(ch.mean()),
                "chamfer_mm_sparse": float(ch[trunc >= 0.5].mean()),
                "s_per_completion": float(np.median(seconds[name])),
            }
        )
    if args.json:
        print(json.dumps({"samples": len(trunc), "rows": rows}, indent=2))
        return
    print(f"{len(trunc)} test samples, {args.data}")
    print("| arm | Chamfer mm, all | truncation >= 50 % | s per completion |")
    print("|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['arm']} | {r['chamfer_mm']:.2f} | {r['chamfer_mm_sparse']:.2f} |"
            f" {r['s_per_completion']:.2f} |"
        )


if __name__ == "__main__":
    main()
