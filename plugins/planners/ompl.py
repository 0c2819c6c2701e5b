"""The ``ompl`` planner: OMPL's sampling planners in joint space (RRTConnect by default).

OMPL checks motions at a resolution that is a fraction of the space's extent and was
seen cutting through obstacles at its default, so the resolution is set from the
problem and the simplified path is checked again densely before it is returned.

Motions (the planner's edges and the shortcuts of the simplification) are checked by a
motion validator that densifies the segment at ``problem.resolution`` and checks its
states in one batched call (a spread of eight first, then the rest). Where the problem
has ``is_valid_fast`` (a conservative model, e.g. the simulator's spheres), it screens
every batch and only the states it rejects are asked to the exact ``is_valid``, up to
the first really invalid one: the search gets the exact answers at the fast model's
cost wherever it sees free space. The returned path is always checked with
``is_valid``.

With ``PlanningProblem.max_checks`` the search ends after that many checked states
(batched or not, each counts; looked at once per planner iteration) instead of at a
deadline, so a seeded query gives the same path on any machine under any load.
"""

from __future__ import annotations

import time

import numpy as np

from tactilekit import hookimpl
from tactilekit.errors import InputError
from tactilekit.interfaces import Planner, PlanningProblem, PlanResult
from tactilekit.planning import densify, first_invalid, time_parametrize

PLANNERS = ("RRTConnect", "RRT", "RRTstar", "PRM", "PRMstar", "KPIECE1", "BKPIECE1", "LBKPIECE1")


#: Shortcut tries of the path simplification (each checks one straight segment).
SHORTCUTS = 24
#: Planners whose motion checks go through the batched validator (the others ask for
#: the last valid state of a motion, which the validator does not compute).
BATCHED = ("RRTConnect", "RRT", "RRTstar", "PRM", "PRMstar")


class _Checker:
    """Validity of a query's states, counting them (batched or not, each state counts).

    With ``problem.is_valid_fast`` (conservative: what it accepts is valid) it screens
    the batch; each state it rejects is asked to the exact ``is_valid``, in order, up
    to the first that really is invalid. Callers only ask whether a state, or all of
    a segment's states, are valid, and that answer is the exact one, at the fast
    model's cost wherever it sees free space.
    """

    def __init__(self, problem: PlanningProblem):
        self.problem = problem
        self.fast = problem.is_valid_fast
        self.checks = 0

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        if not len(Q):
            return np.ones(0, bool)
        self.checks += len(Q)
        exact = self.problem.is_valid
        if self.fast is None:
            return np.asarray(exact(Q), bool)
        ok = np.asarray(self.fast(Q), bool).copy()
        for i in np.flatnonzero(~ok):
            if not exact(Q[i : i + 1])[0]:
                break
            ok[i] = True
        return ok


def _motion_validator(si, checker: _Checker, j: int, resolution: float):
    """An OMPL MotionValidator checking a whole segment in one batched call."""
    from ompl import base as ob

    class BatchedMotionValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2, *rest) -> bool:
            a = np.fromiter((s1[i] for i in range(j)), np.float64, j)
            b = np.fromiter((s2[i] for i in range(j)), np.float64, j)
            if np.array_equal(a, b):
                return True
            # the states after s1 up to and including s2 (s1 was checked when added):
            # a spread of about eight first, the rest only when those are free, so a
            # blocked segment costs about as few checks as OMPL's own bisection
            Q = densify(np.stack([a, b]), resolution)[1:]
            n = len(Q)
            first = np.zeros(n, bool)
            first[np.linspace(0, n - 1, min(n, 8)).astype(int)] = True
            return bool(checker(Q[first]).all() and checker(Q[~first]).all())

    return BatchedMotionValidator(si)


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
    """

    name = "ompl"

    def __init__(self, algorithm: str = "RRTConnect", simplify: bool = True, attempts: int = 2):
        if algorithm not in PLANNERS:
            choices = ", ".join(PLANNERS)
            raise InputError(f"unknown OMPL planner {algorithm!r}; choose from {choices}")
        self.algorithm = algorithm
        self.simplify = simplify
        self.attempts = attempts

    def plan(self, problem: PlanningProblem) -> PlanResult:
        from ompl import base as ob
        from ompl import geometric as og

        _quiet()
        t0 = time.perf_counter()
        j = len(problem.joint_names)
        for q, what in ((problem.start, "start"), (problem.goal, "goal")):
            if first_invalid(problem, np.asarray(q)[None]) is not None:
                return PlanResult(None, f"{what}-invalid", time.perf_counter() - t0)

        if problem.seed is not None:
            _seed(problem.seed)  # before anything of this query creates an RNG
        space = ob.RealVectorStateSpace(j)
        bounds = ob.RealVectorBounds(j)
        for i in range(j):
            bounds.setLow(i, float(problem.lower[i]))
            bounds.setHigh(i, float(problem.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)

        checker = _Checker(problem)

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
                status = "timeout" if budget is None else "budget"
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
            if first_invalid(problem, path) is None:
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
