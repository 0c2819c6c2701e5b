"""The decision's planning queries, planned by this tree and by a baseline tree, same run.

Two measures.

Episodes (the default): runs short arm episodes (gpis completion, OMPL, one torch
thread) with this tree's code. Every planning query the explorer makes is also planned,
right there on the same world, by the ``ompl`` planner and the sphere model of another
source tree of tactilekit (``--baseline``: e.g. ``git archive <commit> | tar -x -C
/tmp/base``), and by this tree's planner without the straight try (``direct=False``);
the three run in an order that rotates from query to query, so the machine's load falls
on all alike. The episode goes on with this tree's plan. Prints, per variant, the
median / p95 / sum of the query times, how many queries succeeded, the median checked
states and the pybullet configurations checked (load-free measures of the work).

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_planning.py
        --baseline /tmp/base [--episodes box-big:grasp-release,duck:palm-rolling]
        [--max-interactions 3] [--json]

Per check (``--per-check``): seeded arm queries like the explorer's (the UR5e with the
Inspire hand; start and goal the IK of palm poses facing a benchmark object near its
surface, on opposite sides; ``max_checks`` the explorer's ``planner_checks``, about a
fifth failing on that budget) planned
by this tree's ``ompl`` planner and, with ``--baseline``, by the baseline tree's planner
module on the same arm and sphere model (so only the planner's own code differs),
alternating which goes first. Prints per variant, all queries and the failed ones
apart, the seconds per check split into the fast (sphere) check, the exact (pybullet)
check (``is_valid``, its own sphere screen included) and the rest (OMPL and the
planner's Python), the exact states and calls, the
fast check's single-state and batched calls, checks per second, and whether every
query gave the same status, path and check count as the baseline. ``--profile FILE``
runs this tree's queries once more under cProfile (stats to FILE, the top printed).

    OMP_WAIT_POLICY=PASSIVE OMP_NUM_THREADS=1 nice -n 5 .venv/bin/python
        benchmarks/bench_planning.py --per-check [--baseline /tmp/base]
        [--objects box-big,duck] [--queries 30] [--profile /tmp/plan.prof] [--json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import importlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _baseline(tree: Path, alias: Path):
    """The baseline tree's ``tactilekit`` as package ``tactilekit_base`` (its own copy
    of every module) and its ``ompl`` planner module."""
    alias.mkdir(parents=True, exist_ok=True)
    for name, target in (("tactilekit_base", tree / "tactilekit"),):
        link = alias / name
        if not link.exists():
            link.symlink_to(target.resolve())
    sys.path.insert(0, str(alias))
    spheres = importlib.import_module("tactilekit_base.sim.spheres")
    collision = importlib.import_module("tactilekit_base.sim.collision")
    # the planner module imports tactilekit (this tree's) for its interfaces: only its
    # own logic is the baseline's
    spec = importlib.util.spec_from_file_location(
        "baseline_ompl", tree / "plugins" / "planners" / "ompl.py"
    )
    ompl = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ompl)
    return spheres, collision, ompl


def _planner_module(tree: Path):
    """The baseline tree's ``ompl`` planner module alone (this tree's tactilekit)."""
    spec = importlib.util.spec_from_file_location(
        "baseline_ompl_only", tree / "plugins" / "planners" / "ompl.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _queries(obj: str, n: int):
    """The robot on ``obj`` (a catalogue name or mesh file) and ``n`` seeded arm queries
    (start, goal, seed) on it, from one side of the object to the other."""
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.plugins import create
    from tactilekit.sim.scene import facing_pose, make_robot, random_direction

    robot = make_robot(load_object(obj), create("gripper", "inspire"), arm="ur5e")
    arm, shape = robot.arm, robot.world.shape
    rng = np.random.default_rng(0)
    # where the explorer plans from and to: palm poses facing the object near its surface
    # (from 2 cm inside its bounding sphere to 5 cm out), the goal on the far side (a new
    # elevation, the opposite azimuth), so that many queries go round the object
    starts, goals = [], []
    for _ in range(20 * n):
        d, e = random_direction(rng), random_direction(rng)
        e[:2] = -d[:2] * np.linalg.norm(e[:2]) / max(np.linalg.norm(d[:2]), 1e-9)
        for out, direction in ((starts, d), (goals, e)):
            out.append(
                facing_pose(shape, direction, rng.uniform(-0.02, 0.05), rng.uniform(-np.pi, np.pi))
            )
    qs, ok_s = arm.ik(np.array(starts))
    qg, ok_g = arm.ik(np.array(goals))
    ok = ok_s & ok_g
    ok[ok] = arm.is_valid(qs[ok]) & arm.is_valid(qg[ok])
    idx = np.flatnonzero(ok)[:n]
    if len(idx) < n:
        print(f"error: only {len(idx)} valid start-goal pairs on {obj}", file=sys.stderr)
        sys.exit(2)
    return robot, [(qs[i], qg[i], seed) for seed, i in enumerate(idx)]


class _Meter:
    """Times and counts the calls into a query's ``is_valid`` and ``is_valid_fast``."""

    def __init__(self, arm):
        self.arm = arm
        self.t = dict(fast1=0.0, fastn=0.0, exact=0.0)
        self.n = dict(fast1=0, fastn=0, fast_states=0, exact=0, exact_states=0)

    def fast(self, Q):
        t = time.perf_counter()
        out = self.arm.is_valid_fast(Q)
        kind = "fast1" if len(Q) == 1 else "fastn"
        self.t[kind] += time.perf_counter() - t
        self.n[kind] += 1
        self.n["fast_states"] += len(Q)
        return out

    def exact(self, Q):
        t = time.perf_counter()
        out = self.arm.is_valid(Q)
        self.t["exact"] += time.perf_counter() - t
        self.n["exact"] += 1
        self.n["exact_states"] += len(Q)
        return out


def _problem(arm, start, goal, seed: int, checks: int, exact, fast):
    from tactilekit.interfaces import PlanningProblem

    # a time limit that never ends a query: the budget does, as in the explorer
    return PlanningProblem(
        arm.joint_names, arm.lower, arm.upper, start, goal, exact,
        time_limit=600.0, seed=seed, max_checks=checks, is_valid_fast=fast,
    )  # fmt: skip


def _summary(rows: list[dict]) -> dict:
    checks = sum(r["checks"] for r in rows)
    total = sum(r["s"] for r in rows)
    fast = sum(r["t"]["fast1"] + r["t"]["fastn"] for r in rows)
    exact = sum(r["t"]["exact"] for r in rows)

    def n(key):
        return sum(r["n"][key] for r in rows)

    def us(x, d):
        return 1e6 * x / d if d else float("nan")

    return {
        "queries": len(rows),
        "failed": sum(not r["ok"] for r in rows),
        "checks": checks,
        "s": total,
        "us_per_check": us(total, checks),
        "fast_us_per_check": us(fast, checks),
        "exact_us_per_check": us(exact, checks),
        "rest_us_per_check": us(total - fast - exact, checks),
        "checks_per_s": checks / total if total else float("nan"),
        "fast_states": n("fast_states"),
        "fast_single_calls": n("fast1"),
        "fast_single_us_per_call": us(sum(r["t"]["fast1"] for r in rows), n("fast1")),
        "fast_batched_calls": n("fastn"),
        "fast_batched_us_per_state": us(
            sum(r["t"]["fastn"] for r in rows), n("fast_states") - n("fast1")
        ),
        "exact_calls": n("exact"),
        "exact_states": n("exact_states"),
        "exact_us_per_state": us(exact, n("exact_states")),
    }


def per_check(args) -> None:
    from bench_decision import object_files

    from tactilekit.explore.episode import ExploreConfig
    from tactilekit.plugins import create

    variants = {"this tree": type(create("planner", "ompl"))}
    if args.baseline is not None:
        variants["baseline"] = _planner_module(args.baseline).OMPLPlanner
    budget = ExploreConfig().planner_checks
    rows: dict[str, list[dict]] = {name: [] for name in variants}
    same = []
    folder = tempfile.TemporaryDirectory()
    files = object_files(Path(folder.name))
    files["duck"] = next(v for k, v in files.items() if k.startswith("duck"))
    scenes = [_queries(files.get(obj, obj), args.queries) for obj in args.objects.split(",")]
    turn = 0
    for robot, queries in scenes:
        arm = robot.arm
        for start, goal, seed in queries:
            names = list(variants)
            names = names[turn % len(names) :] + names[: turn % len(names)]
            turn += 1
            got = {}
            for name in names:
                meter = _Meter(arm)
                problem = _problem(arm, start, goal, seed, budget, meter.exact, meter.fast)
                t = time.perf_counter()
                res = variants[name]().plan(problem)
                dt = time.perf_counter() - t
                got[name] = res
                rows[name].append(
                    {"s": dt, "ok": res.ok, "checks": res.checks or 0, "t": meter.t, "n": meter.n}
                )
            if "baseline" in got:
                a, b = got["this tree"], got["baseline"]
                same.append(
                    a.status == b.status
                    and a.checks == b.checks
                    and (a.ok == b.ok)
                    and (not a.ok or np.array_equal(a.trajectory.positions, b.trajectory.positions))
                )
    out = {}
    for name, r in rows.items():
        out[name] = _summary(r)
        out[name + ", failed queries"] = _summary([x for x in r if not x["ok"]])
    if same:
        out["same status, path and checks as the baseline"] = f"{sum(same)}/{len(same)}"
    if args.profile:
        import cProfile

        def again():
            for robot, queries in scenes:
                arm = robot.arm
                for start, goal, seed in queries:
                    problem = _problem(
                        arm, start, goal, seed, budget, arm.is_valid, arm.is_valid_fast
                    )
                    variants["this tree"]().plan(problem)

        cProfile.runctx("again()", globals(), {"again": again}, str(args.profile))
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        keys = [
            ("queries (failed)", lambda v: f"{v['queries']} ({v['failed']})"),
            ("checks", lambda v: f"{v['checks']}"),
            ("us / check", lambda v: f"{v['us_per_check']:.1f}"),
            ("fast us / check", lambda v: f"{v['fast_us_per_check']:.1f}"),
            ("exact us / check", lambda v: f"{v['exact_us_per_check']:.1f}"),
            ("rest us / check", lambda v: f"{v['rest_us_per_check']:.1f}"),
            ("checks / s", lambda v: f"{v['checks_per_s']:.0f}"),
            ("exact states (calls)", lambda v: f"{v['exact_states']} ({v['exact_calls']})"),
            ("exact us / state", lambda v: f"{v['exact_us_per_state']:.0f}"),
            (
                "fast: single calls, us each",
                lambda v: f"{v['fast_single_calls']}, {v['fast_single_us_per_call']:.0f}",
            ),
            (
                "fast: batched calls, us / state",
                lambda v: f"{v['fast_batched_calls']}, {v['fast_batched_us_per_state']:.1f}",
            ),
        ]
        tables = {k: v for k, v in out.items() if isinstance(v, dict)}
        print("| | " + " | ".join(tables) + " |")
        print("|---" * (len(tables) + 1) + "|")
        for label, fmt in keys:
            print(f"| {label} | " + " | ".join(fmt(v) for v in tables.values()) + " |")
        for k, v in out.items():
            if not isinstance(v, dict):
                print(f"{k}: {v}")
    if args.profile:
        import pstats

        # after the JSON, not into it
        stream = sys.stderr if args.json else sys.stdout
        pstats.Stats(str(args.profile), stream=stream).sort_stats("tottime").print_stats(15)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="another tactilekit tree")
    ap.add_argument("--episodes", default="box-big:grasp-release,duck:palm-rolling")
    ap.add_argument("--max-interactions", type=int, default=3)
    ap.add_argument("--per-check", action="store_true", help="seeded queries, s per check")
    ap.add_argument("--objects", default="box-big,duck", help="with --per-check")
    ap.add_argument("--queries", type=int, default=30, help="per object, with --per-check")
    ap.add_argument("--profile", type=Path, help="with --per-check: cProfile stats file")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.baseline is None and not args.per_check:
        print("error: --baseline is needed (but for --per-check)", file=sys.stderr)
        sys.exit(2)
    if args.baseline is not None and not (args.baseline / "plugins" / "planners").is_dir():
        print(f"error: {args.baseline} is not a tactilekit source tree", file=sys.stderr)
        sys.exit(2)
    if args.per_check:
        per_check(args)
        return

    import torch

    torch.set_num_threads(1)
    from dataclasses import replace

    from bench_decision import object_files

    from tactilekit.explore.episode import ExploreConfig
    from tactilekit.explore.run import EpisodeSpec, run_episode
    from tactilekit.plugins import create
    from tactilekit.sim import collision
    from tactilekit.sim._pb import p

    alias = Path(tempfile.mkdtemp(prefix="tk-baseline-"))
    b_spheres, b_collision, b_ompl = _baseline(args.baseline, alias)
    Planner = type(create("planner", "ompl"))
    plan = Planner.plan
    models: dict[int, object] = {}
    rows: dict[str, list[dict]] = {"baseline": [], "this tree": [], "this tree, direct=False": []}
    turn = [0]
    calls = [0]
    closest = p.getClosestPoints

    def counting(*a, **k):
        calls[0] += 1
        return closest(*a, **k)

    def variants(problem):
        arm = problem.is_valid.__self__
        world = arm.world
        if id(world) not in models:
            models[id(world)] = b_spheres.SphereModel(world)
        old = models[id(world)]
        base_problem = replace(
            problem,
            is_valid=lambda q: b_collision.is_valid(world, q, screen=old),
            is_valid_fast=old.check,
        )
        return {
            "baseline": lambda: b_ompl.OMPLPlanner().plan(base_problem),
            "this tree": lambda: plan(Planner(), problem),
            "this tree, direct=False": lambda: plan(Planner(direct=False), problem),
        }

    def compare(self, problem):
        if problem.is_valid_fast is None or not hasattr(problem.is_valid, "__self__"):
            return plan(self, problem)
        todo = variants(problem)
        names = list(todo)
        k = turn[0] % len(names)
        turn[0] += 1
        out = None
        for name in names[k:] + names[:k]:
            calls[0] = 0
            t = time.perf_counter()
            res = todo[name]()
            dt = time.perf_counter() - t
            rows[name].append(
                {"s": dt, "ok": res.ok, "checks": res.checks or 0, "pybullet": calls[0]}
            )
            if name == "this tree":
                out = res
        return out

    Planner.plan = compare
    p.getClosestPoints = counting
    collision.p.getClosestPoints = counting
    b_collision.p.getClosestPoints = counting
    try:
        with tempfile.TemporaryDirectory() as folder:
            files = object_files(Path(folder))
            files["duck"] = next(v for k, v in files.items() if k.startswith("duck"))
            for item in args.episodes.split(","):
                obj, mode = item.split(":")
                run_episode(
                    EpisodeSpec(object=files.get(obj, obj), mode=mode, completer="gpis", trial=1),
                    ExploreConfig(max_interactions=args.max_interactions),
                )
    finally:
        Planner.plan = plan
        p.getClosestPoints = closest
    out = {}
    for name, r in rows.items():
        s = np.array([x["s"] for x in r])
        out[name] = {
            "queries": len(r),
            "ok": int(sum(x["ok"] for x in r)),
            "median_s": float(np.median(s)) if len(s) else float("nan"),
            "p95_s": float(np.percentile(s, 95)) if len(s) else float("nan"),
            "sum_s": float(s.sum()),
            "median_checks": float(np.median([x["checks"] for x in r])) if r else float("nan"),
            "pybullet_pairs": int(sum(x["pybullet"] for x in r)),
        }
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print("| variant | queries (ok) | median / p95 s | sum s | median checks | pybullet pairs |")
    print("|---|---|---|---|---|---|")
    for name, v in out.items():
        print(
            f"| {name} | {v['queries']} ({v['ok']}) | {v['median_s']:.3f} / {v['p95_s']:.3f} "
            f"| {v['sum_s']:.1f} | {v['median_checks']:.0f} | {v['pybullet_pairs']} |"
        )


if __name__ == "__main__":
    main()
