"""How far the measured contacts lie from the true surface: the floor under "contacts to
the belief" (issue 12's item 5), set by the sensor model's noise.

For each sample (the same ones ``bench_completers.py`` takes), the mean over its contacts
of the distance to the true surface, taken as the nearest of the tangent planes of the
``k`` nearest of the record's true points (with their true normals). Per split, overall
and per category, in mm.

    .venv/bin/python benchmarks/contact_noise.py --data data/primitives --data data/urdf-test
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from tactilekit.data import TactileDataset
from tactilekit.evaluation import sample_order


def contact_noise(points: np.ndarray, gt: np.ndarray, gt_normals: np.ndarray, k: int = 4):
    """Each contact's distance to the true surface's nearest tangent plane.

    Parameters
    ----------
    points : (m, 3) float64
        Measured contacts.
    gt : (n, 3) float64
        True surface points.
    gt_normals : (n, 3) float64
        Their unit normals.

    Returns
    -------
    distances : (m,) float64
    """
    _, j = cKDTree(gt).query(points, k=k)
    j = np.asarray(j).reshape(len(points), k)
    offsets = np.einsum("mki,mki->mk", points[:, None] - gt[j], gt_normals[j])
    return np.abs(offsets).min(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", action="append", required=True, help="dataset dir, repeatable")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=48, help="samples per dataset")
    args = ap.parse_args()
    for data in args.data:
        ds = TactileDataset(data, args.split)
        per: dict[str, list[float]] = {}
        for i in sample_order(ds, args.limit):
            cloud, rec, _ = ds.sample(int(i))
            d = contact_noise(cloud.points, rec.gt_points, rec.gt_normals)
            for key in ("all", rec.category):
                per.setdefault(key, []).append(1000.0 * float(d.mean()))
        cells = ", ".join(f"{c} {np.mean(v):.2f}" for c, v in per.items() if c != "all")
        head = f"{data} ({args.split}, {len(per['all'])} samples)"
        print(f"{head}: {np.mean(per['all']):.2f} mm ({cells})")


if __name__ == "__main__":
    main()
