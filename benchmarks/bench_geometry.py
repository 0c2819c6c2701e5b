"""Speed of the geometry core against its targets.

    python benchmarks/bench_geometry.py [--points 1000000] [--repeat 5]

Measures signed-distance queries per second for each catalogue primitive (target
>= 1M/s) and for a 5k-face mesh (target >= 100k/s; the one-off build is reported
separately), and the Chamfer distance between two 2048-point clouds (target <= 5 ms).
Each figure is the best of ``--repeat`` wall-clock runs on one thread of numpy.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import platform
import time

import numpy as np
from _common import best_time as best_of

from tactilekit.geometry import (
    MeshShape,
    chamfer_distance,
    get_object,
    object_names,
)
from tactilekit.testing import lumpy_mesh


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000, help="queries per primitive run")
    ap.add_argument("--mesh-points", type=int, default=200_000, help="queries per mesh run")
    ap.add_argument("--repeat", type=int, default=5, help="runs per figure (best is kept)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows: list[tuple[str, str, float, str, float]] = []

    def add(what, value, unit, target, higher_better=True):
        ratio = value / target if higher_better else target / value
        rows.append((what, f"{value:,.3g} {unit}", target, unit, ratio))

    for name in object_names():
        shape = get_object(name)
        q = rng.uniform(-0.08, 0.08, (args.points, 3))  # the object and 2-3 cm around it
        t = best_of(lambda s=shape, q=q: s.sdf(q), args.repeat)
        add(f"sdf {name}", len(q) / t / 1e6, "M/s", 1.0)
        t = best_of(lambda s=shape, q=q: s.sdf_and_normals(q), args.repeat)
        add(f"sdf+normals {name}", len(q) / t / 1e6, "M/s", 1.0)

    mesh = lumpy_mesh()
    t0 = time.perf_counter()
    shape = MeshShape(mesh).prepare()
    build = time.perf_counter() - t0
    add(f"mesh build ({len(mesh.faces)} faces)", build, "s", 5.0, higher_better=False)
    lo, hi = shape.bounds
    q_box = rng.uniform(lo - 0.02, hi + 0.02, (args.mesh_points, 3))
    p, n = shape.sample_surface(args.mesh_points, rng)
    q_near = p + n * rng.uniform(-0.003, 0.003, (args.mesh_points, 1))
    for label, q in [("bounds+2cm", q_box), ("within 3 mm", q_near)]:
        t = best_of(lambda q=q: shape.sdf(q), args.repeat)
        add(f"mesh sdf, {label}", len(q) / t / 1e3, "k/s", 100.0)
        t = best_of(lambda q=q: shape.sdf_and_normals(q), args.repeat)
        add(f"mesh sdf+normals, {label}", len(q) / t / 1e3, "k/s", 100.0)

    a = rng.normal(size=(2048, 3)) * 0.03
    b = rng.normal(size=(2048, 3)) * 0.03
    t = best_of(lambda: chamfer_distance(a, b), max(args.repeat, 50))
    add("chamfer 2048 x 2048", t * 1e3, "ms", 5.0, higher_better=False)

    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"numpy {np.__version__}, best of {args.repeat}"
    )
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>14}  {'target':>12}  {'x target':>8}")
    for what, value, target, unit, ratio in rows:
        tgt = f"{'>=' if unit in ('M/s', 'k/s') else '<='} {target:g} {unit}"
        flag = "" if ratio >= 1 else "  BELOW TARGET"
        print(f"{what:<{width}}  {value:>14}  {tgt:>12}  {ratio:>8.2f}{flag}")


if __name__ == "__main__":
    main()
