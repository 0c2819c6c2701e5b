"""The built-in planners against the conformance suite and real joint-space obstacles."""

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.interfaces import PlanningProblem
from tactilekit.planning import densify, first_invalid, time_parametrize
from tactilekit.plugins import create
from tactilekit.testing import check_planner

NAMES = tuple(f"j{i}" for i in range(6))
LO, HI = -np.pi * np.ones(6), np.pi * np.ones(6)


def sphere_obstacle(centre, radius):
    def valid(q):
        return np.linalg.norm(np.atleast_2d(q) - centre, axis=1) > radius

    return valid


def six_joint_problem(valid, start, goal, **options) -> PlanningProblem:
    """A query from ``start`` to ``goal`` in the six-joint test space (NAMES, LO, HI)."""
    return PlanningProblem(NAMES, LO, HI, start, goal, valid, **options)


@pytest.mark.parametrize("name", ["linear", "ompl"])
def test_conformance(name):
    check_planner(create("planner", name))


def test_ompl_goes_around_what_linear_cannot():
    start, goal = -np.ones(6), np.ones(6)
    valid = sphere_obstacle(np.zeros(6), 1.0)
    problem = six_joint_problem(valid, start, goal, time_limit=5.0, resolution=0.02)
    assert create("planner", "linear").plan(problem).status == "collision"
    res = create("planner", "ompl").plan(problem)
    assert res.ok, res.status
    assert first_invalid(problem, res.trajectory.positions) is None
    np.testing.assert_allclose(res.trajectory.positions[[0, -1]], [start, goal])
    assert res.planning_time < 5.0


def test_ompl_other_algorithm_and_bad_name():
    res = create("planner", "ompl", algorithm="RRTstar").plan(
        six_joint_problem(
            lambda q: np.ones(len(q), bool), np.zeros(6), np.ones(6) * 0.5, time_limit=0.5
        )
    )
    assert res.ok
    with pytest.raises(InputError, match="unknown OMPL planner"):
        create("planner", "ompl", algorithm="Dijkstra")


def test_ompl_reports_invalid_goal():
    valid = sphere_obstacle(np.ones(6), 0.1)
    problem = six_joint_problem(valid, np.zeros(6), np.ones(6), time_limit=0.5)
    res = create("planner", "ompl").plan(problem)
    assert not res.ok and res.status == "goal-invalid"


def test_densify_and_time():
    path = np.array([[0.0, 0.0], [1.0, 0.5]])
    dense = densify(path, 0.1)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.1 + 1e-12
    np.testing.assert_array_equal(dense[[0, -1]], path)
    traj = time_parametrize(("a", "b"), path, speed=0.5)
    assert traj.duration == pytest.approx(2.0)


def test_first_invalid_respects_limits():
    problem = PlanningProblem(
        ("a",),
        np.array([-1.0]),
        np.array([1.0]),
        np.zeros(1),
        np.zeros(1),
        lambda q: np.ones(len(q), bool),
    )
    assert first_invalid(problem, np.array([[0.0], [2.0]])) is not None
    assert first_invalid(problem, np.array([[0.0], [0.9]])) is None


def test_ompl_with_a_seed_gives_the_same_path_and_another_seed_another():
    start, goal = -np.ones(6), np.ones(6)
    valid = sphere_obstacle(np.zeros(6), 1.0)
    planner = create("planner", "ompl")

    def path(seed):
        problem = six_joint_problem(valid, start, goal, time_limit=5.0, resolution=0.02, seed=seed)
        res = planner.plan(problem)
        assert res.ok, res.status
        return res.trajectory.positions

    a, b, c = path(7), path(8), path(7)
    np.testing.assert_array_equal(a, c)
    assert a.shape != b.shape or not np.array_equal(a, b)


def test_ompl_check_budget_makes_a_seeded_query_independent_of_load():
    """The same seed and budget give the same path however slow each check is."""
    import time

    start, goal = -np.ones(6), np.ones(6)
    free = sphere_obstacle(np.zeros(6), 1.0)
    planner = create("planner", "ompl")

    def path(delays):
        def valid(q):
            time.sleep(float(delays.uniform(0, 2e-4)))  # a machine under varying load
            return free(q)

        problem = six_joint_problem(
            valid, start, goal, time_limit=5.0, resolution=0.02, seed=3, max_checks=20000
        )
        res = planner.plan(problem)
        assert res.ok, res.status
        return res.trajectory.positions

    a = path(np.random.default_rng(0))
    b = path(np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)


def test_ompl_check_budget_bounds_the_work_of_an_impossible_query():
    import time

    start, goal = -np.ones(6), np.ones(6)
    inside = sphere_obstacle(np.zeros(6), 1.0)

    def run(delays) -> tuple[str, int]:
        calls = 0

        def valid(q):
            nonlocal calls
            calls += len(q)
            time.sleep(float(delays.uniform(0, 1e-4)))  # a machine under varying load
            # The goal sits in a sealed pocket: no path exists.
            sealed = np.abs(np.linalg.norm(q - goal, axis=1) - 0.3) < 0.05
            return inside(q) & ~sealed

        problem = six_joint_problem(
            valid, start, goal, time_limit=60.0, resolution=0.02, seed=1, max_checks=500
        )
        res = create("planner", "ompl", attempts=2).plan(problem)
        assert not res.ok
        return res.status, calls

    status, calls = run(np.random.default_rng(0))
    assert status == "budget"
    # The planner looks at the budget once per iteration, so an attempt can overrun it
    # by one extension's motion check, but never by more.
    assert calls < 2 * 500 * 1.5
    # The same work to the check under another load, where a time limit would not be.
    assert run(np.random.default_rng(1)) == (status, calls)


def test_ompl_searches_on_the_fast_check_in_batches_and_ends_on_the_exact_one():
    """The fast (conservative) check takes the search's many states, whole segments at a
    time; the exact one checks the returned path, and a fast check that lets a bad
    path through cannot make the planner return it."""
    start, goal = -np.ones(6), np.ones(6)
    free = sphere_obstacle(np.zeros(6), 1.0)
    exact_calls, exact_states, fast_batches, rejected = [], [], [], [0]

    def exact(q):
        exact_calls.append(len(q))
        exact_states.extend(s.tobytes() for s in q)
        return free(q)

    def fast(q):  # conservative: a bigger obstacle
        fast_batches.append(len(q))
        ok = sphere_obstacle(np.zeros(6), 1.1)(q)
        rejected[0] += int((~ok).sum())
        return ok

    problem = six_joint_problem(
        exact, start, goal, time_limit=5.0, resolution=0.02, seed=3, max_checks=20000,
        is_valid_fast=fast,
    )  # fmt: skip
    res = create("planner", "ompl").plan(problem)
    assert res.ok, res.status
    assert first_invalid(six_joint_problem(free, start, goal), res.trajectory.positions) is None
    assert max(fast_batches) > 1
    # exact: the start, the goal, states the fast check rejected (in small chunks), and
    # the final path, densely: each state once, every state of the path
    dense = densify(res.trajectory.positions, 0.02)
    assert len(set(exact_states)) == len(exact_states)
    assert {s.tobytes() for s in dense} <= set(exact_states)
    assert len(exact_states) - exact_calls[-1] - 2 <= 2 * rejected[0]
    assert sum(fast_batches) > 5 * (len(exact_states) - exact_calls[-1]), (
        sum(fast_batches),
        exact_calls,
    )
    # the budget counts states, batched or not, and a segment asked again as often as
    # it is asked, though answered from memory (the fast check sees it once): the same
    # count as without the memory (test_ompl_per_check_savings_give_the_same_paths...)
    assert sum(fast_batches) <= res.checks

    def optimistic(q):  # wrong: sees no obstacle at all
        return np.ones(len(q), bool)

    bad = six_joint_problem(
        free, start, goal, time_limit=5.0, resolution=0.02, seed=3, max_checks=2000,
        is_valid_fast=optimistic,
    )  # fmt: skip
    res = create("planner", "ompl").plan(bad)
    assert not res.ok and res.status == "invalid-path"


def test_ompl_batched_query_is_reproducible():
    start, goal = -np.ones(6), np.ones(6)
    free = sphere_obstacle(np.zeros(6), 1.0)

    def path():
        problem = six_joint_problem(
            free, start, goal, time_limit=5.0, resolution=0.02, seed=5, max_checks=20000,
            is_valid_fast=sphere_obstacle(np.zeros(6), 1.05),
        )  # fmt: skip
        res = create("planner", "ompl").plan(problem)
        assert res.ok, res.status
        return res.trajectory.positions, res.checks

    (a, na), (b, nb) = path(), path()
    np.testing.assert_array_equal(a, b)
    assert na == nb


def test_ompl_takes_a_free_straight_segment_and_otherwise_searches_as_before():
    """``direct``: a free straight segment is the path (no search); where it is blocked
    the search finds the same path as without the straight try."""
    start, goal = -np.ones(6), np.ones(6)
    free = sphere_obstacle(np.zeros(6), 1.0)
    opts = dict(time_limit=5.0, resolution=0.02, seed=3, max_checks=20000)
    fast = sphere_obstacle(np.zeros(6), 1.05)

    beside = np.array([-1.0, -1, -1, -1, -1, 1])  # the segment passes the obstacle by
    clear = six_joint_problem(free, start, beside, is_valid_fast=fast, **opts)
    res = create("planner", "ompl").plan(clear)
    assert res.ok and len(res.trajectory) == 2
    np.testing.assert_array_equal(res.trajectory.positions, [start, beside])
    assert res.checks == len(densify(res.trajectory.positions, 0.02)) - 1

    blocked = six_joint_problem(free, start, goal, is_valid_fast=fast, **opts)
    a = create("planner", "ompl").plan(blocked)
    b = create("planner", "ompl", direct=False).plan(blocked)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)
    assert a.checks > b.checks  # the straight try's states count too


def test_ompl_says_which_limit_ended_a_failed_search():
    # the goal sits in a pocket no path reaches: the search runs until a limit stops it
    def walled(q):
        q = np.atleast_2d(q)
        r = np.linalg.norm(q - np.ones(6), axis=1)
        return (r < 0.2) | (r > 0.4)

    def query(**limits):
        problem = six_joint_problem(walled, -np.ones(6), np.ones(6), seed=1, **limits)
        return create("planner", "ompl").plan(problem)

    assert query(max_checks=300, time_limit=60.0).status == "budget"
    assert query(max_checks=10**9, time_limit=0.3).status == "timeout"


# -- the per-check savings change no answer ----------------------------------------------
# The checker as it was before the exact check's probe order and the segment memory
# (issue 14): the rejected states in order, in chunks of 2, 4, 8, ..., every segment
# checked again each time it is asked. The planner must give the same status, path and check
# count with it as with the shipped one: only the work behind an answer may differ.


def _reference_call(self, Q):
    if not len(Q):
        return np.ones(0, bool)
    self.checks += len(Q)
    if self.fast is None:
        return self.exact(Q)
    ok = np.asarray(self.fast(Q), bool).copy()
    rejected = np.flatnonzero(~ok)
    pos, size = 0, 2
    while pos < len(rejected):
        chunk = rejected[pos : pos + size]
        ans = self.exact(Q[chunk])
        ok[chunk] = ans
        if not ans.all():
            break
        pos += size
        size *= 2
    return ok


def _reference_segment_free(checker, a, b, resolution):
    Q = densify(np.stack([a, b]), resolution)[1:]
    n = len(Q)
    first = np.zeros(n, bool)
    first[np.linspace(0, n - 1, min(n, 8)).astype(int)] = True
    return bool(checker(Q[first]).all() and checker(Q[~first]).all())


class _Counted:
    """A validity function counting the states it is asked about."""

    def __init__(self, fn):
        self.fn, self.states = fn, 0

    def __call__(self, q):
        self.states += len(q)
        return self.fn(q)


def _both_ways(problem, monkeypatch, **options):
    """The plan of ``problem`` by the shipped planner and by the reference checker, with
    the states each asked the fast and the exact check: [(result, fast, exact)] * 2."""
    from dataclasses import replace

    import tactilekit_plugins.planners.ompl as ompl_planner

    out = []
    for reference in (False, True):
        exact = _Counted(problem.is_valid)
        fast = None if problem.is_valid_fast is None else _Counted(problem.is_valid_fast)
        with monkeypatch.context() as m:
            if reference:
                m.setattr(ompl_planner._Checker, "__call__", _reference_call)
                m.setattr(ompl_planner, "_segment_free", _reference_segment_free)
            res = create("planner", "ompl", **options).plan(
                replace(problem, is_valid=exact, is_valid_fast=fast)
            )
        out.append((res, 0 if fast is None else fast.states, exact.states))
    return out


def _assert_same(new, old):
    assert (new.status, new.checks) == (old.status, old.checks)
    if old.ok:
        np.testing.assert_array_equal(new.trajectory.positions, old.trajectory.positions)


def test_ompl_per_check_savings_give_the_same_paths_and_checks(monkeypatch):
    """Seeded queries around a ball (a conservative fast model 25 % bigger: runs of
    states it rejects wrongly; some from and to states within that margin), through a
    straight free segment, and into a sealed pocket (failing on the budget): the same
    status, path and checks as the reference, with fewer states asked to the fast model
    (the simplification's repeated segments)."""
    start, goal = -np.ones(6), np.ones(6)
    free = sphere_obstacle(np.zeros(6), 1.0)
    big = sphere_obstacle(np.zeros(6), 1.25)

    def sealed(q):  # the goal in a shell no path crosses
        q = np.atleast_2d(q)
        return free(q) & ~(np.abs(np.linalg.norm(q - goal, axis=1) - 0.3) < 0.05)

    def sealed_fast(q):
        q = np.atleast_2d(q)
        return big(q) & ~(np.abs(np.linalg.norm(q - goal, axis=1) - 0.3) < 0.07)

    beside = np.array([-1.0, -1, -1, -1, -1, 1])
    near = np.ones(6) * 1.1 / np.sqrt(6)  # inside the fast model's margin

    def query(valid, to, seed, checks, fast, start=start):
        return six_joint_problem(
            valid, start, to, time_limit=60.0, resolution=0.02, seed=seed, max_checks=checks,
            is_valid_fast=fast,
        )  # fmt: skip

    queries = (
        [(query(free, goal, s, 20000, big), {}) for s in (3, 4)]
        + [(query(free, near, s, 20000, big, start=-near), {}) for s in (3, 4, 5)]
        + [
            (query(free, goal, 6, 20000, big), {"direct": False}),
            (query(free, beside, 1, 20000, big), {}),
            (query(sealed, goal, 1, 500, sealed_fast), {}),
            (query(sealed, goal, 2, 500, None), {}),  # the exact check alone
        ]
    )
    fast_new = fast_old = 0
    statuses = []
    for problem, options in queries:
        (new, f_new, _), (old, f_old, _) = _both_ways(problem, monkeypatch, **options)
        _assert_same(new, old)
        statuses.append(old.status)
        fast_new, fast_old = fast_new + f_new, fast_old + f_old
    assert statuses.count("exact") == 7 and statuses.count("budget") == 2
    assert fast_new < fast_old


def test_ompl_arm_queries_give_the_same_paths_and_checks_as_before(monkeypatch):
    """The explorer's kind of query (the UR5e and the Inspire hand near the big box, the
    sphere model screening pybullet), solved or failing on the budget: the same status,
    path and checks as the reference checker (the answers are pybullet's, whatever the
    sphere model rejects)."""
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.sim.scene import make_robot, random_start_pose

    robot = make_robot(load_object("box-big"), create("gripper", "inspire"), arm="ur5e")
    with robot:
        arm = robot.arm
        rng = np.random.default_rng(0)
        poses = np.array(
            [
                random_start_pose(robot.world.shape, rng, standoff=rng.uniform(0.01, 0.05))
                for _ in range(60)
            ]
        )
        q, ok = arm.ik(poses)
        q = q[ok][arm.is_valid(q[ok])]
        statuses = []
        for k in (0, 7, 11):  # solved after a blocked straight try, failed, solved
            problem = PlanningProblem(
                arm.joint_names, arm.lower, arm.upper, q[k], q[-1 - k], arm.is_valid,
                time_limit=60.0, seed=k, max_checks=200, is_valid_fast=arm.is_valid_fast,
            )  # fmt: skip
            (new, _, _), (old, _, _) = _both_ways(problem, monkeypatch)
            _assert_same(new, old)
            statuses.append(old.status)
    assert statuses == ["exact", "budget", "exact"]
