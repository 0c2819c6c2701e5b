"""Exploration episodes end to end on the simulator, with a fast completer."""

import contextlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.explore.episode import ExploreConfig
from tactilekit.explore.run import EpisodeSpec, run_episode
from tactilekit.record import read_recording
from tactilekit.types import Belief

FAST = dict(n_points=256, max_plans=4)


def test_floating_episode_gathers_and_improves(tmp_path):
    rows = []
    res, _ = run_episode(
        EpisodeSpec(object="box-small", mode="grazing", completer="superquadric", seed=1),
        ExploreConfig(max_interactions=4, arm=False, **FAST),
        out=tmp_path,
        on_interaction=rows.append,
    )
    assert 1 <= res.n_interactions <= 4 and len(rows) == res.n_interactions
    assert rows[0]["contacts"] > 0 and rows[-1]["total_contacts"] >= rows[0]["contacts"]
    assert all("chamfer_mm" in r for r in rows)
    # the paper's measures beside ours: the accumulated cloud's volume never shrinks, and
    # the dense Chamfer comes with every belief
    vols = [r["cloud_volume_mm3"] for r in rows]
    assert vols[0] > 0 and vols == sorted(vols)
    assert all(r["chamfer_dense_mm"] > 0 for r in rows if "chamfer_mm" in r)
    assert res.summary()["cloud_volume_per_interaction_mm3"] == vols[-1] / len(rows)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["stop_reason"] == res.stop_reason
    assert saved["spec"]["seed"] == 1 and "torch" in saved["versions"]
    # which beliefs counted towards convergence, and the minimum they were held to
    least = saved["config"]["convergence_min_new_contacts"]
    assert least == ExploreConfig().convergence_min_new_contacts >= 1
    for r in saved["per_interaction"]:
        if "completion_error" not in r:
            assert r["convergence_counted"] == (r["contacts"] >= least)
    rec = read_recording(tmp_path / "episode.mcap")
    assert rec.complete and rec.topics["/metrics"].count == res.n_interactions
    assert rec.topics["/belief"].count >= 1 and "/ground_truth" in rec.topics
    assert (tmp_path / "episode.png").stat().st_size > 10_000


def test_arm_episode_plans_and_executes(tmp_path):
    res, summary = run_episode(
        EpisodeSpec(object="ball-small", mode="rolling", completer="gpis", planner="ompl"),
        ExploreConfig(max_interactions=2, **FAST),
    )
    first, second = res.interactions
    assert first["contacts"] > 0
    assert second["planned"] >= 1 and second["ik_ok"] > 0
    assert second["motion_cost"] > 0 and second["score"] <= second["ig"]
    assert summary["stop_reason"] in ("max-interactions", "converged")


def test_same_seed_same_episode():
    spec = EpisodeSpec(object="cylinder-small", mode="grasp", completer="superquadric", seed=4)
    cfg = dict(max_interactions=3, arm=False, **FAST)
    a = run_episode(spec, ExploreConfig(**cfg))[0]
    b = run_episode(spec, ExploreConfig(**cfg))[0]
    assert [r["contacts"] for r in a.interactions] == [r["contacts"] for r in b.interactions]
    np.testing.assert_allclose(a.belief.points, b.belief.points)


def test_cli_explore_floating_and_errors(tmp_path):
    runner = CliRunner()
    res = runner.invoke(
        build_app(),
        [
            "explore",
            "--mode",
            "adaptive",
            "--object",
            "box-small",
            "--completer",
            "superquadric",
            "--floating",
            "--max-interactions",
            "2",
            "--out",
            str(tmp_path),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["interactions"] >= 1 and (tmp_path / "episode.mcap").exists()
    res = runner.invoke(
        build_app(),
        ["explore", "--gripper", "parallel-jaw", "--mode", "rolling", "--out", str(tmp_path)],
    )
    assert res.exit_code == 2 and "needs a gripper with palm" in res.stderr
    res = runner.invoke(build_app(), ["explore", "--policy", "curious", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "policy" in res.stderr
    res = runner.invoke(
        build_app(), ["explore", "--planner", "rrt", "--completer", "gpis", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and "unknown planner" in res.stderr


@pytest.mark.parametrize("policy", ["spread"])
def test_spread_policy_uses_samples(policy):
    res, _ = run_episode(
        EpisodeSpec(object="ball-small", mode="rolling", completer="gpis", seed=2),
        ExploreConfig(max_interactions=2, arm=False, policy=policy, **FAST),
    )
    assert res.config["n_samples"] >= 2 and res.n_interactions == 2


def _cloud(points: np.ndarray, normals: np.ndarray):
    from tactilekit.types import TactileCloud

    n = len(points)
    return TactileCloud(
        points=points,
        normals=normals,
        pressure=np.ones(n),
        sensor_ids=np.zeros(n, np.int32),
        taxel_ids=np.zeros(n, np.int32),
        interaction=np.zeros(n, np.int32),
        time=np.zeros(n),
    )


def _sphere_explorer(n: int, radius: float, axis: int, above: float):
    """A floating-hand explorer, a spherical belief of ``n`` points and the contacts on
    its cap where coordinate ``axis`` of the unit normal exceeds ``above``."""
    from types import SimpleNamespace

    from tactilekit.explore.episode import Explorer

    rng = np.random.default_rng(0)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cap = u[:, axis] > above
    cfg = ExploreConfig()
    ex = Explorer(
        SimpleNamespace(arm=None), None, None, {}, "palm-rolling", cfg, np.random.default_rng(1)
    )
    return Belief(radius * u, u), _cloud(radius * u[cap], u[cap]), cfg, ex


def test_a_missed_target_takes_the_gain_away_from_its_neighbourhood():
    from types import SimpleNamespace

    belief, cloud, cfg, ex = _sphere_explorer(2000, 0.03, 0, 0.5)

    def target(decision):
        return decision.pose[:3, 3] + cfg.candidates.standoff * decision.pose[:3, 2]

    first, _ = ex.decide(belief, cloud)
    # only a link met the object: the target alone is ruled out
    info = {"approach_status": "link-contact"}
    ex.missed.append(ex._missed_segment(first.pose, SimpleNamespace(approach_distance=0.15), info))
    ex.rng = np.random.default_rng(1)  # the same candidates again
    second, cand = ex.decide(belief, cloud)
    assert np.linalg.norm(target(second) - target(first)) > cfg.miss_radius
    near = np.linalg.norm(cand.targets - target(first), axis=1) < cfg.miss_radius
    assert near.any() and (cand.ig[near] == 0).all() and (cand.ig[~near] > 0).any()


def test_an_approach_that_touched_nothing_rules_out_the_line_it_swept():
    from types import SimpleNamespace

    belief, cloud, cfg, ex = _sphere_explorer(4000, 0.04, 2, 0.6)
    # an approach from 10 cm out on +x, along -x, right through the belief's centre
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]
    pose[:3, 3] = [0.1, 0.0, 0.0]
    info = {
        "approach_status": "no-contact",
        "palm_position_m": pose[:3, 3].tolist(),
        "approach_direction": pose[:3, 2].tolist(),
    }
    seg = ex._missed_segment(pose, SimpleNamespace(approach_distance=0.15), info)
    np.testing.assert_allclose(seg, [[0.1, 0, 0], [-0.05, 0, 0]], atol=1e-12)
    ex.missed.append(seg)
    _, cand = ex.decide(belief, cloud)
    line = np.linalg.norm(cand.targets[:, 1:], axis=1) < cfg.miss_radius  # near the x axis
    target = pose[:3, 3] + cfg.candidates.standoff * pose[:3, 2]
    far_from_target = np.linalg.norm(cand.targets - target, axis=1) > cfg.miss_radius
    # both sides of the belief lie on the swept line: the far side too (x < 0)
    assert (line & far_from_target).any() and (cand.ig[line] == 0).all()
    assert (cand.ig[~line] > 0).any()


def test_a_belief_that_is_only_the_touched_patch_is_not_taken_for_a_covered_shape():
    # box-big palm-rolling trial 4 (docs/results.md): one touch of a face, and a belief
    # within 5 mm of its contacts everywhere; the loop stopped as "covered" at 45 mm.
    from types import SimpleNamespace

    from tactilekit.explore.episode import Explorer

    g = np.linspace(-0.015, 0.015, 7)
    patch = np.c_[np.array(np.meshgrid(g, g)).reshape(2, -1).T, np.full(49, 0.2)]
    up = np.tile([0.0, 0.0, 1.0], (49, 1))
    cfg = ExploreConfig()
    ex = Explorer(
        SimpleNamespace(arm=None), None, None, {}, "palm-rolling", cfg, np.random.default_rng(1)
    )
    decision, cand = ex.decide(Belief(patch, up), _cloud(patch, up))
    assert decision.pose is not None and decision.reason != "covered"
    # the candidates are behind the face, where the object must be, away from the patch
    assert len(cand) and (cand.targets[:, 2] < 0.2).all()
    assert (cand.d_min > cfg.candidates.threshold).all()
    # a shape touched all round, which the belief does not exceed, is covered
    belief, cloud, _, ex = _sphere_explorer(400, 0.03, 0, -2.0)
    decision, cand = ex.decide(belief, cloud)
    assert decision.reason == "covered" and not len(cand)


def test_segment_distances_match_a_dense_sampling_of_each_segment():
    from tactilekit.explore.episode import segment_distances

    rng = np.random.default_rng(3)
    pts = rng.normal(size=(50, 3))
    segs = rng.normal(size=(4, 2, 3))
    segs[3, 1] = segs[3, 0]  # a point
    d = segment_distances(pts, segs)
    t = np.linspace(0, 1, 20001)
    for k, (a, b) in enumerate(segs):
        line = a + t[:, None] * (b - a)
        brute = np.linalg.norm(pts[:, None] - line[None], axis=2).min(axis=1)
        np.testing.assert_allclose(d[:, k], brute, atol=1e-3)


def test_same_seed_same_episode_with_the_arm_and_ompl():
    spec = EpisodeSpec(object="ball-small", mode="grasp", completer="superquadric", seed=2)
    # Queries end on a budget of validity checks, not a deadline: only the seed decides,
    # not the machine's load (with a 0.5 s limit this once failed in a loaded full run).
    cfg = dict(max_interactions=3, **FAST)
    a = run_episode(spec, ExploreConfig(**cfg))[0]
    with _cpu_hogs():  # the same episode on a machine busy with other work
        b = run_episode(spec, ExploreConfig(**cfg))[0]
    assert [r["contacts"] for r in a.interactions] == [r["contacts"] for r in b.interactions]
    assert [r.get("motion_cost") for r in a.interactions] == [
        r.get("motion_cost") for r in b.interactions
    ]
    np.testing.assert_array_equal(a.belief.points, b.belief.points)


@contextlib.contextmanager
def _cpu_hogs():
    """One busy process per core for the duration of the block."""
    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"])
        for _ in range(os.cpu_count() or 1)
    ]
    try:
        yield
    finally:
        for h in hogs:
            h.kill()
            h.wait()


def test_a_first_touch_too_thin_to_complete_starts_over_from_the_next_pose():
    # From above, the grasp closes on box-big's 90 mm top with one or two taxels only.
    # (ideal sensing: the realistic approach re-aims past this thin first touch)
    spec = EpisodeSpec(
        object="box-big", mode="grasp", completer="superquadric", trial=0, sensor="ideal"
    )
    res, summary = run_episode(spec, ExploreConfig(max_interactions=3, **FAST))
    first, second = res.interactions[:2]
    assert "completion_error" in first and first["total_contacts"] < 3
    assert "chamfer_mm" in second and second["total_contacts"] >= 3
    assert summary["final_chamfer_mm"] is not None and res.stop_reason != "too-few-contacts"


def test_an_arm_stuck_in_the_object_is_jogged_free():
    from tactilekit.explore.episode import Explorer
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.plugins import create
    from tactilekit.sim.scene import facing_pose, make_robot

    robot = make_robot(load_object("box-small"), create("gripper", "inspire"), arm=True)
    try:
        arm = robot.arm
        shape = robot.shape
        # The bounding sphere is 52 mm from the centre, the top face 30 mm: the palm
        # ends 13 mm inside the box.
        pose = facing_pose(shape, np.array([0.0, 0.0, 1.0]), standoff=-0.035)
        q, ok = arm.ik(pose[None], seed=arm.joint_positions())
        assert ok[0]
        robot.set_arm(q[0])
        assert not arm.is_valid(arm.joint_positions()[None])[0]
        ex = Explorer(
            robot, None, None, {}, "palm-rolling", ExploreConfig(), np.random.default_rng(0)
        )
        assert ex._escape()
        assert arm.is_valid(arm.joint_positions()[None])[0]
        assert np.abs(arm.joint_positions() - q[0]).max() <= 0.4  # a jog, not a new pose
    finally:
        robot.close()


class _ContractOnly:
    """A robot (or arm) that answers only what its contract in tactilekit.interfaces
    declares: an explorer reaching past it (``robot.world``, ``world.kin``) fails."""

    def __init__(self, target, contract):
        self._target = target
        self._names = {n for n in dir(contract) if not n.startswith("_")}
        self._names |= set(contract.__annotations__)

    def __getattr__(self, name):
        if name not in self._names:
            raise AttributeError(f"{name!r} is not part of the contract")
        value = getattr(self._target, name)
        if name == "arm" and value is not None:
            from tactilekit.interfaces import Arm

            return _ContractOnly(value, Arm)
        return value


def test_the_explorer_needs_nothing_beyond_the_robot_contract():
    from tactilekit.explore.episode import Explorer, start_pose_for_trial
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.interfaces import Robot
    from tactilekit.plugins import create
    from tactilekit.sim.scene import make_robot

    sim = make_robot(load_object("ball-small"), create("gripper", "inspire"), arm=True)
    with sim:
        mode = create("contact_mode", "rolling")
        ex = Explorer(
            _ContractOnly(sim, Robot), create("completer", "gpis"), create("planner", "linear"),
            {mode.name: mode}, mode.name, ExploreConfig(max_interactions=2, **FAST),
            np.random.default_rng(0),
        )  # fmt: skip
        res = ex.run(start_pose_for_trial(sim.shape, 0))
    assert res.n_interactions == 2, res.stop_reason
    assert res.interactions[1]["planned"] >= 1 and res.interactions[1]["contacts"] > 0
