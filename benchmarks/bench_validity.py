"""Batched validity on the sphere model against pybullet's exact check, one core.

On random arm configurations near the object (around IK solutions of palm poses from
2 cm inside to 3 cm outside its bounding sphere, joints jittered by 0.15 rad), split
over four objects (two primitives, a tilted one pybullet holds as a hull, a non-convex
mesh), prints for each: the sphere model's and pybullet's configurations per second and
their ratio (measured in the same run), how many configurations the spheres call free
that pybullet finds colliding (must be 0), and the false-positive rate (pybullet-free
configurations the spheres call colliding). With ``--episodes`` it also runs short arm
episodes with and without the sphere model and prints the median and p95 of the
decision step's validity, planning and total times. With ``--arms`` it measures the
same for each arm named (the UR5e by default; ``all``: every registered arm), ``-n``
configurations per arm, whether or not the arm's spec has ``sphere_model`` set (that is
what this measures). With ``--baseline FILE`` (a ``tactilekit/sim/spheres.py`` of another
revision, e.g. ``git show HEAD~1:tactilekit/sim/spheres.py > /tmp/spheres_old.py``) it
also times that file's model on the same configurations, alternating with this one's,
and checks that both give the same answers. ``--cpu-time`` times the sphere models by
this process's CPU time instead of the wall time (pybullet stays wall time).

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_validity.py [-n 100000]
        [--arms ur5e,panda | all] [--episodes 3] [--baseline FILE] [--cpu-time] [--json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import json
import sys
import time

import numpy as np
from _common import wall_times

OBJECTS = ("ball-small", "box-big", "cylinder-dr", "lumpy-mesh")
EPISODES = (("ball-small", "rolling"), ("box-big", "grasp"), ("cylinder-small", "grazing"))


def _object(name: str):
    if name == "lumpy-mesh":
        from tactilekit.geometry.shapes import MeshShape
        from tactilekit.testing import lumpy_mesh

        return MeshShape(lumpy_mesh())
    from tactilekit.geometry.catalogue import load_object

    return load_object(name)


def _baseline_module(path: str):
    """The sphere model module in ``path``, loaded inside ``tactilekit.sim`` (its
    relative imports resolve there)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("tactilekit.sim._spheres_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _cpu_call(fn) -> float:
    """CPU seconds of one call of ``fn()`` (this process: less disturbed by other jobs on
    a shared machine than the wall time)."""
    t = time.process_time()
    fn()
    return time.process_time() - t


def validity(
    n_total: int, arm: str = "ur5e", baseline: str | None = None, cpu_time: bool = False
) -> list[dict]:
    from tactilekit.plugins import create
    from tactilekit.sim import collision
    from tactilekit.sim.scene import make_robot
    from tactilekit.testing import near_object_configurations

    rows = []
    for name in OBJECTS:
        robot = make_robot(_object(name), create("gripper", "inspire"), arm=arm)
        with robot:
            Q = near_object_configurations(robot, n_total // len(OBJECTS), np.random.default_rng(0))
            t = time.perf_counter()
            model = robot.arm.spheres
            build = time.perf_counter() - t
            fast = model.check(Q)
            models = [model]
            if baseline:
                models.append(_baseline_module(baseline).SphereModel(robot.world))
                base = models[1].check(Q)
            # the fastest of 3 calls each, alternating when there is a baseline
            best = [np.inf] * len(models)
            for _ in range(3):
                for i, m in enumerate(models):
                    call = lambda Q=Q, m=m: m.check(Q)  # noqa: E731
                    best[i] = min(best[i], _cpu_call(call) if cpu_time else wall_times(call, 1)[0])
            t_fast = best[0]
            t = time.perf_counter()
            exact = collision.is_valid(robot.world, Q)
            t_exact = time.perf_counter() - t
            t = time.perf_counter()
            # what SimArm.is_valid does for an arm with sphere_model set
            screened = collision.is_valid(robot.world, Q, screen=model)
            t_screened = time.perf_counter() - t
            free = int(exact.sum())
            rows.append(
                {
                    "arm": arm,
                    "object": name,
                    "configurations": len(Q),
                    "pybullet_free": free,
                    "spheres_per_s": len(Q) / t_fast,
                    "pybullet_per_s": len(Q) / t_exact,
                    "ratio": t_exact / t_fast,
                    "screened_is_valid_per_s": len(Q) / t_screened,
                    "screened_equals_pybullet": bool(np.array_equal(screened, exact)),
                    "unsafe": int(np.sum(fast & ~exact)),
                    "false_positive_rate": float(np.sum(~fast & exact) / max(free, 1)),
                    "model_build_s": build,
                }
            )
            if baseline:
                rows[-1] |= {
                    "baseline_per_s": len(Q) / best[1],
                    "speedup": best[1] / t_fast,
                    "baseline_equal": bool(np.array_equal(base, fast)),
                }
    return rows


def episodes(count: int) -> dict[str, dict[str, float]]:
    """Decision-step times of short arm episodes with the sphere model and without."""
    from tactilekit.explore.episode import ExploreConfig
    from tactilekit.explore.run import EpisodeSpec, run_episode
    from tactilekit.sim import collision
    from tactilekit.sim.robot import SimArm

    fast_fn, valid_fn = SimArm.is_valid_fast, SimArm.is_valid
    out = {}
    for label in ("pybullet only", "sphere model"):
        if label == "pybullet only":  # what main did before the sphere model
            SimArm.is_valid_fast = lambda self, q, hand_object=True, margin=0.0: collision.is_valid(
                self.world, q, margin, hand_object
            )
            SimArm.is_valid = SimArm.is_valid_fast
        else:
            SimArm.is_valid_fast, SimArm.is_valid = fast_fn, valid_fn
        times: dict[str, list[float]] = {"validity": [], "planning": [], "ik": [], "decision": []}
        for obj, mode in EPISODES[:count]:
            res, _ = run_episode(
                EpisodeSpec(object=obj, mode=mode, completer="gpis", planner="ompl", trial=1),
                ExploreConfig(max_interactions=5, n_points=512),
            )
            # a row's time_*_s are of the decision that chose its touch; its decision_s
            # is the whole decision made after it
            for row in res.interactions:
                for k in ("validity", "planning", "ik"):
                    if f"time_{k}_s" in row:
                        times[k].append(row[f"time_{k}_s"])
                if "decision_s" in row:
                    times["decision"].append(row["decision_s"])
        out[label] = {
            f"{k}_{s}": float(np.percentile(v, q)) if v else float("nan")
            for k, v in times.items()
            for s, q in (("median", 50), ("p95", 95))
        } | {"decisions": len(times["decision"])}
    SimArm.is_valid_fast, SimArm.is_valid = fast_fn, valid_fn
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=100_000, help="configurations over all objects")
    ap.add_argument("--arms", default="ur5e", help="comma-separated arm names, or all")
    ap.add_argument("--episodes", type=int, default=0, help="short arm episodes to time (0-3)")
    ap.add_argument("--baseline", help="a spheres.py of another revision to time beside this one")
    ap.add_argument(
        "--cpu-time", action="store_true", help="time the sphere models by CPU time, not wall"
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    import torch

    from tactilekit.errors import UnknownNameError
    from tactilekit.plugins import get_registry

    # each arm once (the registry lists aliases too: franka is the panda)
    known = sorted({get_registry().get("arm", n).name for n in get_registry().names("arm")})
    arms = known if args.arms == "all" else [a for a in args.arms.split(",") if a]
    for a in arms:
        try:
            get_registry().get("arm", a)
        except UnknownNameError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
    if args.baseline and not os.path.isfile(args.baseline):
        print(f"error: no baseline file {args.baseline}", file=sys.stderr)
        raise SystemExit(2)
    torch.set_num_threads(1)  # one core, as a benchmark trial runs
    rows = [r for a in arms for r in validity(args.n, a, args.baseline, args.cpu_time)]
    eps = episodes(args.episodes) if args.episodes else {}
    if args.json:
        print(json.dumps({"validity": rows, "episodes": eps}, indent=1))
        return
    extra = " baseline /s | speedup | same answers |" if args.baseline else ""
    print("| arm | object | configurations | spheres /s | pybullet /s | ratio "
          f"| screened is_valid /s | unsafe | false positives |{extra}")  # fmt: skip
    print("|---" * (9 + 3 * bool(args.baseline)) + "|")
    for r in rows:
        line = (
            f"| {r['arm']} | {r['object']} | {r['configurations']} ({r['pybullet_free']} free) "
            f"| {r['spheres_per_s']:.0f} | {r['pybullet_per_s']:.0f} | {r['ratio']:.1f} "
            f"| {r['screened_is_valid_per_s']:.0f} | {r['unsafe']} "
            f"| {100 * r['false_positive_rate']:.1f} % |"
        )
        if args.baseline:
            line += f" {r['baseline_per_s']:.0f} | {r['speedup']:.2f} | {r['baseline_equal']} |"
        print(line)
    for a in arms:  # over all objects: configurations over the summed best times
        mine = [r for r in rows if r["arm"] == a]
        n = sum(r["configurations"] for r in mine)
        rate = n / sum(r["configurations"] / r["spheres_per_s"] for r in mine)
        text = f"{a}: spheres {rate:.0f} configurations/s over all objects"
        if args.baseline:
            base = n / sum(r["configurations"] / r["baseline_per_s"] for r in mine)
            text += f", baseline {base:.0f}/s, speedup {rate / base:.2f}"
        print(text)
    for label, t in eps.items():
        print(
            f"{label}: {t['decisions']} decisions; validity median {t['validity_median']:.3f} s "
            f"p95 {t['validity_p95']:.3f} s; planning median {t['planning_median']:.3f} s "
            f"p95 {t['planning_p95']:.3f} s; IK median {t['ik_median']:.3f} s; decision "
            f"median {t['decision_median']:.3f} s p95 {t['decision_p95']:.3f} s"
        )


if __name__ == "__main__":
    main()
