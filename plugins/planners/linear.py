"""The ``linear`` planner: straight joint interpolation, checked densely.

The baseline against OMPL: it succeeds exactly when the straight joint-space segment
is collision-free, and costs one batched validity check.
"""

from __future__ import annotations

import time

import numpy as np

from tactilekit import hookimpl
from tactilekit.interfaces import Planner, PlanningProblem, PlanResult
from tactilekit.planning import first_invalid, time_parametrize


class LinearPlanner(Planner):
    """Straight line in joint space; refuses when any densely checked state collides."""

    name = "linear"

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        path = np.vstack([problem.start, problem.goal])
        bad = first_invalid(problem, path)
        elapsed = time.perf_counter() - t0
        if bad is not None:
            status = "start-invalid" if bad == 0 else "collision"
            return PlanResult(None, status, elapsed)
        return PlanResult(time_parametrize(problem.joint_names, path), "exact", elapsed)


@hookimpl
def tactilekit_register_planners(register):
    register("linear", LinearPlanner, "Joint-space straight line, densely collision-checked")
