"""A plugin package written against the previous release's docs keeps working.

Each kind is written the old way: names passed to ``register`` as strings with
positional descriptions, a completer that overrides ``complete`` itself (there was no
``_predict``), no ``TACTILEKIT_PLUGIN_API`` declaration. The registry must take them
all, and they must run where the built-ins run.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from tactilekit import hookimpl
from tactilekit.interfaces import (
    Completer,
    ContactMode,
    Planner,
    PlanningProblem,
    PlanResult,
)
from tactilekit.planning import time_parametrize
from tactilekit.plugins import load_registry
from tactilekit.types import Belief


class PressMode(ContactMode):
    """Approach, then press a little further (old style: no surfaces, no select)."""

    name = "legacy-press"
    requires = frozenset({"palm"})

    def interact(self, robot, rng):
        robot.move_keeping_contact(np.zeros(3))
        return {"pressed": True}


with pytest.warns(DeprecationWarning):

    class CentroidCompleter(Completer):
        """Old style: overrides complete() directly."""

        name = "legacy-centroid"

        def complete(self, cloud, n_points=2048, n_samples=1, rng=None):
            rng = np.random.default_rng(0) if rng is None else rng
            centre = cloud.points.mean(axis=0)
            d = rng.normal(size=(n_points, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            return Belief(points=centre + 0.03 * d)


class StraightPlanner(Planner):
    name = "legacy-straight"

    def plan(self, problem: PlanningProblem) -> PlanResult:
        path = np.stack([problem.start, problem.goal])
        return PlanResult(time_parametrize(problem.joint_names, path), "exact", 0.0)


@hookimpl
def tactilekit_register_contact_modes(register):
    register("legacy-press", PressMode, "press after the approach", aliases=("press",))


@hookimpl
def tactilekit_register_completers(register):
    register("legacy-centroid", CentroidCompleter, "a sphere at the contacts' centroid")


@hookimpl
def tactilekit_register_planners(register):
    register("legacy-straight", StraightPlanner)


LEGACY = types.SimpleNamespace(
    tactilekit_register_contact_modes=tactilekit_register_contact_modes,
    tactilekit_register_completers=tactilekit_register_completers,
    tactilekit_register_planners=tactilekit_register_planners,
)


@pytest.fixture(scope="module")
def registry():
    reg = load_registry(plugins=[("legacy", LEGACY)])
    assert [b for b in reg.broken if b.provider.plugin == "legacy"] == []
    return reg


def test_old_style_plugins_register_beside_the_builtins(registry):
    assert registry.get("contact_mode", "press").name == "legacy-press"
    assert registry.get("completer", "legacy-centroid").description.startswith("a sphere")
    assert "legacy-straight" in registry.names("planner")
    assert "inspire" in registry.names("gripper") and "spvd" in registry.names("completer")


def test_old_style_mode_and_completer_run_on_the_simulated_hand(registry):
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.sim.scene import facing_pose, make_robot, placed

    shape = load_object("ball-small")
    gripper = registry.create("gripper", "inspire")
    mode = registry.create("contact_mode", "press")
    assert mode.select(gripper, None, np.zeros(3), np.array([0.0, 0.0, 1.0])) is mode
    with make_robot(shape, gripper) as robot:
        robot.reset_palm_pose(facing_pose(placed(shape), np.array([1.0, 0.0, 0.0]), 0.04))
        touch = mode.run(robot, 0, np.random.default_rng(0))
    assert touch.contact and touch.info["pressed"] and len(touch.frame) > 0
    belief = registry.create("completer", "legacy-centroid").complete(touch.frame, n_points=64)
    assert belief.points.shape == (64, 3)
    assert belief.info["completer"] == "legacy-centroid" and belief.info["time_s"] >= 0


def test_old_style_planner_plans(registry):
    names = tuple(f"j{i}" for i in range(6))
    problem = PlanningProblem(
        names,
        -np.ones(6),
        np.ones(6),
        np.zeros(6),
        np.full(6, 0.5),
        lambda q: np.ones(len(q), bool),
    )
    res = registry.create("planner", "legacy-straight").plan(problem)
    assert res.ok and np.allclose(res.trajectory.positions[-1], 0.5)
