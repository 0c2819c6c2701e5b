"""Beliefs beside the truth: a grid of test samples (rows) by completers (columns).

.venv/bin/python scripts/plot_beliefs.py --data data/heldout --limit 5 \
    --out docs/completion/beliefs.png spvd-noise \
    "spvd-noise:checkpoint=plugins/completers/spvd/weights/spvd-noise-teacher.safetensors"

Each panel is one sample seen from the same direction: the true surface's points (blue,
first column) or the belief's 2048 points (orange), the contacts in black, and the
panel's title the Chamfer distance and the piling (``tactilekit.evaluation.piling``: 1
for an even cover, several where the points pile onto the measured patches). The
samples are the evaluation's (``sample_order``), so they are the ones the tables in
docs/completion.md count. Arms are ``name[:key=value,...]`` as for
``benchmarks/bench_completers.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def main() -> None:
    from _common import parse_arm

    from tactilekit.data import TactileDataset
    from tactilekit.evaluation import piling, sample_order
    from tactilekit.geometry.metrics import chamfer_distance
    from tactilekit.plugins import create

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arms", nargs="+", help="name[:key=value,...], one column each")
    ap.add_argument("--data", required=True, help="dataset dir")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=5, help="samples (rows)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--names", help="the columns' titles, comma-separated (default: the arms)")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = TactileDataset(args.data, args.split)
    order = sample_order(ds, args.limit)
    names = args.names.split(",") if args.names else args.arms
    if len(names) != len(args.arms):
        ap.error(f"--names gives {len(names)} titles for {len(args.arms)} arms")
    completers = []
    for arm in args.arms:
        name, options = parse_arm(arm)
        completers.append(create("completer", name, **options))
    cols = 1 + len(completers)
    fig = plt.figure(figsize=(2.6 * cols, 2.6 * len(order)))
    for row, i in enumerate(order):
        cloud, rec, level = ds.sample(int(i))
        gt = np.asarray(rec.gt_points, np.float64)
        panels = [("truth", gt, f"{rec.category}, {level:.0%} cut")]
        for label, comp in zip(names, completers, strict=True):
            pts = comp.complete(cloud, n_points=2048, rng=np.random.default_rng(args.seed)).points
            cd = 1000.0 * chamfer_distance(pts, gt)
            panels.append((label, pts, f"{cd:.1f} mm, piling {piling(pts, gt, cloud.points):.1f}"))
        for col, (label, pts, title) in enumerate(panels):
            ax = fig.add_subplot(len(order), cols, row * cols + col + 1, projection="3d")
            ax.scatter(*pts.T, s=0.6, c="tab:blue" if col == 0 else "tab:orange", alpha=0.5)
            ax.scatter(*cloud.points.T, s=0.6, c="black")
            ax.set_title((f"{label}\n" if row == 0 else "") + title, fontsize=7)
            lo, hi = gt.min(0), gt.max(0)
            mid, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.1
            for set_lim, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
                set_lim(m - half, m + half)
            ax.view_init(elev=25, azim=45)
            ax.set_axis_off()
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95, wspace=0, hspace=0.1)
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
