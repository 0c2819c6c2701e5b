"""The ``ompl`` planner: OMPL's sampling planners in joint space (RRTConnect by default).

OMPL checks motions at a resolution that is a fraction of the space's extent and was
seen cutting through obstacles at its default, so the resolution is set from the
problem and the simplified path is checked again densely before it is returned.

Motions (the planner's edges and the shortcuts of the simplification) are checked by a
motion validator that densifies the segment at ``problem.resolution`` and checks its
states in one batched call (a spread of eight first, then the rest). Where the problem
has ``is_valid_fast`` (a conservative model, e.g. the simulator's spheres), it screens
every batch and only the states it rejects are asked to the exact ``is_valid``, the
likeliest colliding first, up to the first really invalid one: the search gets the
exact answers at the fast model's cost wherever it sees free space. A segment asked
again (the simplification retries the same few vertex pairs) is answered from memory.
The returned path is always checked with ``is_valid``.

With ``PlanningProblem.max_checks`` the search ends after that many checked states
(batched or not, each counts; looked at once per planner iteration) instead of at a
deadline, so a seeded query gives the same path on any machine under any load.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from tactilekit import hookimpl
from tactilekit.errors import InputError
from tactilekit.interfaces import Planner, PlanningProblem, PlanResult
from tactilekit.planning import densify, time_parametrize

PLANNERS = ("RRTConnect", "RRT", "RRTstar", "PRM", "PRMstar", "KPIECE1", "BKPIECE1", "LBKPIECE1")


#: Shortcut tries of the path simplification (each checks one straight segment).
SHORTCUTS = 24
#: Planners whose motion checks go through the batched validator (the others ask for
#: the last valid state of a motion, which the validator does not compute).
BATCHED = ("RRTConnect", "RRT", "RRTstar", "PRM", "PRMstar")


class _Checker:
    """Validity of a query's states, counting them (batched or not, each state counts).

    With ``problem.is_valid_fast`` (conservative: what it accepts is valid) it screens
    the batch; the states it rejects are asked to the exact ``is_valid`` in chunks of 1,
    4, 16, ... up to the chunk holding the first that really is invalid, in the order of
    :func:`_probe_order` (the middle of each run of rejected states first: where the
    fast model sees a collision over a stretch, the real one is deepest inside it, its
    ends being the model's margin). Callers only ask whether a state, or all of a
    segment's states, are valid, and that answer is the exact one, whatever the order,
    at the fast model's cost wherever it sees free space.

    The exact answers are remembered by the state's bytes: a state asked again (the
    final check of the path, whose dense states are those its segments were checked
    with) costs no second exact check. Chunks save the exact check's per-call cost
    (pybullet puts the arm back after each call) at the price of a few states checked
    past the first invalid one; the answers, and so the path, are the same. Segment
    answers are remembered too (:func:`_segment_free`), with the states they counted.
    """

    def __init__(self, problem: PlanningProblem):
        self.problem = problem
        self.fast = problem.is_valid_fast
        self.checks = 0
        self.exact_calls = 0
        self.known: dict[bytes, bool] = {}
        #: (start, end, resolution) of a segment -> (free, states it counted)
        self.segments: dict[tuple[bytes, bytes, float], tuple[bool, int]] = {}

    def exact(self, Q: np.ndarray) -> np.ndarray:
        """(k,) bool: ``problem.is_valid`` of ``Q`` (k, j), remembered per state."""
        known = self.known
        keys = [q.tobytes() for q in Q]
        todo = [i for i, key in enumerate(keys) if key not in known]
        if todo:
            self.exact_calls += 1
            ans = np.asarray(self.problem.is_valid(Q[todo]), bool)
            for i, a in zip(todo, ans.tolist(), strict=True):
                known[keys[i]] = a
        return np.array([known[key] for key in keys], bool)

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        if not len(Q):
            return np.ones(0, bool)
        self.checks += len(Q)
        if self.fast is None:
            return self.exact(Q)
        ok = np.asarray(self.fast(Q), bool).copy()
        rejected = np.flatnonzero(~ok)
        if len(rejected) > 1:
            rejected = rejected[_probe_order(rejected)]
        pos, size = 0, 1
        while pos < len(rejected):
            chunk = rejected[pos : pos + size]
            ans = self.exact(Q[chunk])
            ok[chunk] = ans
            if not ans.all():
                break
            pos += size
            size *= 4
        return ok

    def first_invalid(self, path: np.ndarray) -> int | None:
        """:func:`tactilekit.planning.first_invalid` of ``path`` (t, j), the states
        already answered exactly taken from memory, the others in one exact call."""
        problem = self.problem
        dense = densify(path, problem.resolution)
        inside = np.all((dense >= problem.lower - 1e-9) & (dense <= problem.upper + 1e-9), axis=1)
        ok = inside.copy()
        ok[inside] = self.exact(dense[inside])
        bad = np.flatnonzero(~ok)
        return int(bad[0]) if len(bad) else None


def _motion_validator(si, checker: _Checker, j: int, resolution: float):
    """An OMPL MotionValidator checking a whole segment in one batched call."""
    from ompl import base as ob

    class BatchedMotionValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2, *rest) -> bool:
            a = np.fromiter((s1[i] for i in range(j)), np.float64, j)
            b = np.fromiter((s2[i] for i in range(j)), np.float64, j)
            if np.array_equal(a, b):
                return True
            return _segment_free(checker, a, b, resolution)

    return BatchedMotionValidator(si)


def _segment_free(checker: _Checker, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    """Whether the straight joint-space segment from ``a`` to ``b`` is valid.

    The states after ``a`` up to and including ``b`` (``a`` was checked when added), at
    ``resolution``: a spread of about eight first, the rest only when those are free,
    so a blocked segment costs about as few checks as OMPL's own bisection. A segment
    asked before is answered from memory and counts the states it counted then, so the
    budget, and so the path, are those of checking it again.
    """
    key = (a.tobytes(), b.tobytes(), resolution)
    hit = checker.segments.get(key)
    if hit is not None:
        checker.checks += hit[1]
        return hit[0]
    before = checker.checks
    Q = densify(np.stack([a, b]), resolution)[1:]
    n = len(Q)
    first = np.zeros(n, bool)
    first[np.linspace(0, n - 1, min(n, 8)).astype(int)] = True
    free = bool(checker(Q[first]).all() and checker(Q[~first]).all())
    checker.segments[key] = (free, checker.checks - before)
    return free


# A run is at most a segment's states (hundreds at the explorer's resolution): the cache
# holds every length a query meets, a few MB at most.
@functools.lru_cache(maxsize=2048)
def _bisection_levels(n: int) -> np.ndarray:
    """(n,) int: the depth at which a breadth-first bisection of ``range(n)`` reaches
    each position (the middle 0, the middles of the halves 1, ...)."""
    level = np.zeros(n, np.int64)
    spans, depth = [(0, n)], 0
    while spans:
        nxt = []
        for lo, hi in spans:
            if lo < hi:
                mid = (lo + hi - 1) // 2
                level[mid] = depth
                nxt += [(lo, mid), (mid + 1, hi)]
        spans, depth = nxt, depth + 1
    level.flags.writeable = False  # shared by the cache
    return level


@functools.lru_cache(maxsize=2048)
def _bisection_order(n: int) -> np.ndarray:
    """(n,) int: ``range(n)`` in breadth-first bisection order (one run's probe order)."""
    order = np.argsort(_bisection_levels(n), kind="stable")
    order.flags.writeable = False
    return order


def _probe_order(rejected: np.ndarray) -> np.ndarray:
    """The order in which to ask the exact check about the fast check's rejects.

    ``rejected`` (r,) int, increasing: indices of rejected states along a segment.
    Returns a permutation of ``range(r)``: the runs of consecutive indices bisected
    breadth-first, all runs' middles first (longer runs first: the fast model's margin
    is at a run's ends, a real collision deepest inside it), then their halves' middles,
    and so on. Only the number of exact checks depends on it, not any answer.
    """
    r = len(rejected)
    breaks = np.flatnonzero(np.diff(rejected) != 1) + 1
    if not len(breaks):  # one run, the usual case
        return _bisection_order(r)
    bounds = np.concatenate(([0], breaks, [r]))
    lengths = np.diff(bounds)
    level = np.concatenate([_bisection_levels(int(n)) for n in lengths])
    return np.lexsort((np.arange(r), -np.repeat(lengths, lengths), level))


def _quiet() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)


def _seed(seed: int) -> None:
    """Reseed the generator OMPL draws every new RNG's seed from.

    Each plan builds a fresh SimpleSetup and planner, so their RNGs take the next seeds
    of that generator: reseeding it first makes the query reproducible. OMPL logs an
    error when the seed changes after the first RNG exists; that is expected here.
    """
    from ompl import util as ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**32 - 1) + 1)  # 0 would mean "random"
    ou.setLogLevel(level)


class OMPLPlanner(Planner):
    """OMPL in joint space with the pybullet world as validity checker.

    Parameters
    ----------
    algorithm : str
        One of :data:`PLANNERS`.
    simplify : bool
        Shortcut the raw path (recommended: raw RRT paths wander and cost motion).
    attempts : int
        Solves to try when a found path fails the dense re-check.
    direct : bool
        Try the straight joint-space segment first (one batched check; its states count
        against the budget like the search's): where it is free that is the path, no
        search, and the cheapest in motion. False: search at once (the old behaviour).
    """

    name = "ompl"

    def __init__(
        self,
        algorithm: str = "RRTConnect",
        simplify: bool = True,
        attempts: int = 2,
        direct: bool = True,
    ):
        if algorithm not in PLANNERS:
            choices = ", ".join(PLANNERS)
            raise InputError(f"unknown OMPL planner {algorithm!r}; choose from {choices}")
        self.algorithm = algorithm
        self.simplify = simplify
        self.attempts = attempts
        self.direct = direct

    def plan(self, problem: PlanningProblem) -> PlanResult:
        from ompl import base as ob
        from ompl import geometric as og

        _quiet()
        t0 = time.perf_counter()
        j = len(problem.joint_names)
        checker = _Checker(problem)
        for q, what in ((problem.start, "start"), (problem.goal, "goal")):
            if checker.first_invalid(np.asarray(q, np.float64)[None]) is not None:
                return PlanResult(None, f"{what}-invalid", time.perf_counter() - t0)
        if self.direct:
            a, b = np.asarray(problem.start, np.float64), np.asarray(problem.goal, np.float64)
            if _segment_free(checker, a, b, problem.resolution):
                path = np.stack([a, b])
                if checker.first_invalid(path) is None:  # its states: all answered already
                    traj = time_parametrize(problem.joint_names, path)
                    return PlanResult(traj, "exact", time.perf_counter() - t0, checker.checks)

        if problem.seed is not None:
            _seed(problem.seed)  # before anything of this query creates an RNG
        space = ob.RealVectorStateSpace(j)
        bounds = ob.RealVectorBounds(j)
        for i in range(j):
            bounds.setLow(i, float(problem.lower[i]))
            bounds.setHigh(i, float(problem.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)

        def valid(state) -> bool:
            q = np.fromiter((state[i] for i in range(j)), np.float64, j)
            return bool(checker(q[None])[0])

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(
            min(0.5, problem.resolution / max(space.getMaximumExtent(), 1e-9))
        )
        if self.algorithm in BATCHED:
            validator = _motion_validator(si, checker, j, problem.resolution)
            si.setMotionValidator(validator)
        start, goal = space.allocState(), space.allocState()
        for i in range(j):
            start[i] = float(problem.start[i])
            goal[i] = float(problem.goal[i])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(getattr(og, self.algorithm)(si))
        ss.setup()

        budget = problem.max_checks
        # With a check budget the search stops on the same iteration on any machine
        # under any load; the time limit stays as a hard cap (callers set it generously).
        deadline = t0 + problem.time_limit
        spent = 0

        def stop() -> bool:
            return (budget is not None and checker.checks - spent >= budget) or (
                time.perf_counter() >= deadline
            )

        status = "timeout"
        for _ in range(self.attempts):
            if time.perf_counter() >= deadline:
                break
            spent = checker.checks  # each attempt gets the whole budget
            solved = ss.solve(ob.PlannerTerminationCondition(stop))
            if not (solved and ss.haveExactSolutionPath()):
                # the time cap, not the budget, when it came first (a loaded machine)
                late = budget is None or time.perf_counter() >= deadline
                status = "timeout" if late else "budget"
                continue
            raw = ss.getSolutionPath()
            if self.simplify:
                # A fixed number of shortcut tries, not a deadline: a time-bounded
                # simplification would make the path (and so the episode) depend on the
                # machine's speed; simplifyMax costs seconds of Python validity checks.
                ps = og.PathSimplifier(si)
                ps.reduceVertices(raw, SHORTCUTS, SHORTCUTS)
                ps.collapseCloseVertices(raw, SHORTCUTS, SHORTCUTS)
            states = raw.getStates()
            path = np.array([[s[i] for i in range(j)] for s in states])
            if checker.first_invalid(path) is None:
                traj = time_parametrize(problem.joint_names, path)
                return PlanResult(traj, "exact", time.perf_counter() - t0, checker.checks)
            status = "invalid-path"
            ss.clear()
        return PlanResult(None, status, time.perf_counter() - t0, checker.checks)


@hookimpl
def tactilekit_register_planners(register):
    register(
        "ompl",
        OMPLPlanner,
        "OMPL sampling planners in joint space (RRTConnect by default), densely re-checked",
    )
