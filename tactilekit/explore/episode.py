"""One exploration episode: touch, complete, choose the next touch, until converged.

The paper's loop (section IV-A) with OMPL in place of cuRobo:

0. first contact: from a start pose facing the object, a linear approach along the
   palm normal, aimed at the object's centre, then the contact mode;
1. complete the accumulated cloud into a belief;
2. stop when the Chamfer distance between K consecutive beliefs stays under a threshold
   (or after ``max_interactions``);
3. candidates: importance-sampled under-explored predicted points, palm aligned with the
   predicted normal, random yaw (:mod:`tactilekit.explore.candidates`);
4. feasibility: batched IK within the joint limits, a collision-free start pose, then
   motion planning; IK and validity run lazily, in batches of candidates by gain, only
   as far as the planning order of step 5 needs them (:class:`_Feasible`);
5. score = IG - C_motion; planning runs in descending order of an upper bound on the
   score (IG minus the straight-line joint distance, a lower bound of any path's cost)
   and stops as soon as no remaining candidate can beat the best planned one;
6. execute the best plan and touch with the contact mode.

Beyond the paper: ``policy="spread"`` scores candidates by the spread of several
diffusion samples (uncertainty of the model itself) instead of the coverage distance,
and a contact mode that selects (the ``adaptive`` plugin) picks the mode of each touch
from the predicted surface at its target (:meth:`ContactMode.select`).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import defaults
from ..errors import ExecutionError, InputError
from ..interfaces import Completer, ContactMode, Planner, PlanningProblem, Robot
from ..kinematics import pose_error
from ..types import Belief, TactileCloud, Trajectory
from .candidates import (
    CandidateConfig,
    Candidates,
    information_gain,
    one_sided,
    sample_candidates,
    shell_candidates,
)
from .convergence import MIN_NEW_CONTACTS, Convergence
from .statuses import touch_fields

#: Ground-truth points of the dense Chamfer distance (issue 13: >= 10 000, so the
#: ground truth's own sampling adds little to the distance).
DENSE_GT_POINTS = 16384

#: Per-joint weights of C_motion: the base and shoulder move the most mass.
DEFAULT_JOINT_WEIGHTS = (1.0, 1.0, 1.0, 0.5, 0.5, 0.5)


def default_joint_weights(dof: int) -> np.ndarray:
    """C_motion weights for an arm of ``dof`` joints: 1 for the first half (rounded up:
    base, shoulder, elbow), 0.5 for the wrist; :data:`DEFAULT_JOINT_WEIGHTS` for six."""
    return np.where(np.arange(dof) < (dof + 1) // 2, 1.0, 0.5)


@dataclass
class ExploreConfig:
    """Everything an episode needs besides the plugins (SI units)."""

    max_interactions: int = 20
    n_points: int = 2048
    n_samples: int = 1
    policy: str = "coverage"  # or "spread"
    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    joint_weights: tuple[float, ...] = DEFAULT_JOINT_WEIGHTS
    convergence_threshold: float = defaults.CONVERGENCE_THRESHOLD
    convergence_k: int = defaults.CONVERGENCE_K
    convergence_rule: str = defaults.CONVERGENCE_RULE  # or "absolute", the earlier rule
    convergence_fraction: float = defaults.CONVERGENCE_FRACTION
    # A belief counts towards the K only when its touch measured at least this many
    # contacts (1: only empty touches are left out, the earlier rule).
    convergence_min_new_contacts: int = MIN_NEW_CONTACTS
    # A planning query ends after this many validity checks, not at a deadline, so a
    # seeded episode plans the same on any machine under any load. RRTConnect solves a
    # feasible arm query in 300-1200 checks (about 0.1-0.4 s unloaded); one it has not
    # solved by 1500 is usually blocked, and each such query costs the whole budget.
    planner_checks: int | None = 1500
    # Only a hard cap on one query's wall time (a machine far slower than expected).
    planner_time: float = 10.0
    max_plans: int = 6
    arm: bool = defaults.ARM
    retreat: float = 0.05
    # A touch that measured nothing is evidence of free space where the belief put
    # surface: candidates aiming within this distance of its target get no gain, and,
    # when the approach ran its whole length without touching, within this distance of
    # the line the palm swept (the palm is wider than this, so the corridor is free).
    miss_radius: float = 0.02
    start_direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start_yaw: float = 0.0

    def convergence(self) -> Convergence:
        """A fresh stopping rule of this configuration."""
        return Convergence(
            self.convergence_threshold,
            self.convergence_k,
            self.convergence_rule,
            self.convergence_fraction,
            min_new_contacts=self.convergence_min_new_contacts,
        )

    def __post_init__(self) -> None:
        if self.policy not in ("coverage", "spread"):
            raise InputError(f"policy must be 'coverage' or 'spread', got {self.policy!r}")
        if self.max_interactions < 1:
            raise InputError("max_interactions must be at least 1")
        self.convergence()  # a bad rule, k or threshold fails here, not mid-episode
        if self.policy == "spread" and self.n_samples < 2:
            self.n_samples = 4


@dataclass
class Decision:
    """What one decision step chose, and what it cost."""

    pose: np.ndarray | None
    trajectory: Trajectory | None
    score: float
    ig: float
    motion_cost: float
    candidates: int
    ik_ok: int
    planned: int
    times: dict[str, float]
    reason: str = "ok"
    #: (k,) float64 per candidate: IG - C_motion of the planned ones (NaN for the rest);
    #: IG itself for a floating hand, which moves for free. None when nothing was scored.
    scores: np.ndarray | None = None


#: Candidates in the lazy decision's first batch of IK and validity checks; each later
#: batch is twice the one before, so a decision that needs them all takes a few batches.
DECISION_CHUNK = 32


class _Feasible:
    """The feasible candidates of a decision, best bound first, examined lazily.

    A candidate's bound is its gain less the joint-distance lower bound of its motion
    cost. Before its IK is solved, that bound is known to be at most its *ceiling*: the
    gain less ``min_cost`` (for an arm, the smallest joint weight times the rotation
    between the palm now and the candidate's palm, which no set of joint moves smaller
    than it in sum can make). So IK and validity run on batches of candidates taken by
    ceiling, and a candidate is handed out once no unexamined one (bounds at most the
    next ceiling in line) could have a higher bound: the planner sees the candidates in
    the order a check of all of them would give, and a decision whose first candidates
    plan well never solves the IK of the rest.
    """

    def __init__(
        self,
        cand: Candidates,
        q0: np.ndarray,
        weights: np.ndarray,
        reachable: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]],
        times: dict[str, float],
        min_cost: np.ndarray | None = None,
    ):
        self.ig, self.poses = np.asarray(cand.ig, np.float64), cand.poses
        self.ceil = self.ig if min_cost is None else self.ig - np.asarray(min_cost, float)
        self.order = np.argsort(-self.ceil, kind="stable")
        self.q0, self.weights, self.reachable, self.times = q0, weights, reachable, times
        self.pos, self.chunk = 0, DECISION_CHUNK
        self.heap: list[tuple[float, int, np.ndarray]] = []
        self.n_ik = 0  # IK solved among the examined candidates
        self.n_feasible = 0
        times.setdefault("ik", 0.0)
        times.setdefault("validity", 0.0)

    def _extend(self) -> None:
        idx = self.order[self.pos : self.pos + self.chunk]
        self.pos += len(idx)
        self.chunk *= 2
        q, ok, feasible = self.reachable(self.poses[idx], self.q0, self.times)
        self.n_ik += int(ok.sum())
        self.n_feasible += int(feasible.sum())
        for j in np.flatnonzero(feasible):
            bound = float(self.ig[idx[j]] - np.abs(q[j] - self.q0) @ self.weights)
            heapq.heappush(self.heap, (-bound, int(idx[j]), q[j]))

    def next(self, floor: float | None = None) -> tuple[int, np.ndarray] | None:
        """The feasible candidate (index, joints) with the highest bound not handed out
        yet, or None when there is none or its bound is at most ``floor``."""
        while True:
            ceiling = self.ceil[self.order[self.pos]] if self.pos < len(self.order) else -np.inf
            if self.heap and -self.heap[0][0] >= ceiling:
                bound, i, q = heapq.heappop(self.heap)
                return None if floor is not None and -bound <= floor else (i, q)
            # the unexamined ones' bounds are at most ceiling; the heap's are below it
            if self.pos >= len(self.order) or (floor is not None and ceiling <= floor):
                return None
            self._extend()


@dataclass
class EpisodeResult:
    """Per-interaction metrics, the final belief and why the episode stopped."""

    interactions: list[dict[str, Any]]
    belief: Belief | None
    cloud: TactileCloud
    stop_reason: str
    converged: bool
    wall_time: float
    config: dict[str, Any]

    @property
    def n_interactions(self) -> int:
        return len(self.interactions)

    def summary(self) -> dict[str, Any]:
        last = self.interactions[-1] if self.interactions else {}
        vols = [i["contact_volume_mm3"] for i in self.interactions]
        return {
            "interactions": self.n_interactions,
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "final_chamfer_mm": last.get("chamfer_mm"),
            "final_fscore": last.get("fscore"),
            "contact_volume_per_interaction_mm3": float(np.mean(vols)) if vols else 0.0,
            # the paper's: the accumulated cloud's volume, divided by the interactions
            "cloud_volume_mm3": last.get("cloud_volume_mm3", 0.0),
            "cloud_volume_per_interaction_mm3": (
                last.get("cloud_volume_mm3", 0.0) / self.n_interactions
                if self.n_interactions
                else 0.0
            ),
            "final_chamfer_dense_mm": last.get("chamfer_dense_mm"),
            "final_chamfer_dense_norm": last.get("chamfer_dense_norm"),
            "final_chamfer_model_frame": last.get("chamfer_model_frame"),
            "wall_time_s": self.wall_time,
        }


def _spread_gain(belief: Belief, cand: Candidates, sigma: float) -> np.ndarray:
    """IG from the diffusion samples' disagreement near each candidate's target."""
    from scipy.spatial import cKDTree

    samples = belief.samples
    ref = samples[0]
    spread = np.zeros(len(ref))
    for s in samples[1:]:
        d, _ = cKDTree(s).query(ref)
        spread += d**2
    spread = np.sqrt(spread / max(len(samples) - 1, 1))
    _, idx = cKDTree(ref).query(cand.targets)
    return information_gain(spread[idx], sigma)


class Explorer:
    """Runs the loop on a :class:`~tactilekit.interfaces.Robot`.

    It uses the robot only through the contract (``tactilekit.interfaces``): the touch
    primitives the modes drive, :meth:`~Robot.reset_palm_pose`, :meth:`~Robot.execute`
    and, with an arm, :attr:`Robot.arm` (joint names, limits, joints now, batched IK,
    batched validity). A robot whose ``arm`` is None is a floating hand: candidates are
    taken by gain alone and the palm is put at them directly.
    """

    def __init__(
        self,
        robot: Robot,
        completer: Completer,
        planner: Planner,
        modes: dict[str, ContactMode],
        mode: str,
        config: ExploreConfig,
        rng: np.random.Generator,
        ground_truth: np.ndarray | None = None,
        recorder: Any = None,
        on_interaction: Callable[[dict[str, Any]], None] | None = None,
    ):
        self.robot = robot
        self.completer = completer
        self.planner = planner
        self.modes = modes
        self.mode = mode
        self.cfg = config
        self.rng = rng
        self.gt = ground_truth
        self.rec = recorder
        self.on_interaction = on_interaction
        self.weights = np.asarray(config.joint_weights, float)
        dof = len(robot.arm.joint_names) if robot.arm is not None else len(self.weights)
        if len(self.weights) != dof:
            if tuple(config.joint_weights) != DEFAULT_JOINT_WEIGHTS:
                raise InputError(
                    f"joint_weights has {len(self.weights)} values for the arm's {dof} joints"
                )
            self.weights = default_joint_weights(dof)  # another arm than a 6-joint one
        self.clock = 0.0
        # (2, 3) segments of known free space: a missed target (both ends the same) or
        # the line an approach swept without touching anything.
        self.missed: list[np.ndarray] = []
        from ..sim.clearance import approach_check, support_height

        self._hand_clear = approach_check(robot, config.candidates.standoff)
        self._floor = support_height(robot)

    # -- the decision step -------------------------------------------------------------
    def decide(self, belief: Belief, cloud: TactileCloud) -> tuple[Decision, Candidates]:
        cfg = self.cfg
        times: dict[str, float] = {}
        t = time.perf_counter()
        cand = sample_candidates(belief, cloud.points, self.rng, cfg.candidates, self._floor)
        stand_in = not len(cand) and one_sided(cloud.normals)
        if stand_in:  # the belief adds nothing to a patch seen from one side
            cand = shell_candidates(
                cloud.points, cloud.normals, self.rng, cfg.candidates, self._floor
            )
        if cfg.policy == "spread" and belief.samples is not None and len(cand) and not stand_in:
            cand.ig = _spread_gain(belief, cand, cfg.candidates.sigma)
        if self.missed and len(cand):
            d = segment_distances(cand.targets, np.asarray(self.missed))
            cand.ig = np.where(d.min(axis=1) < cfg.miss_radius, 0.0, cand.ig)
        times["candidates"] = time.perf_counter() - t
        if not len(cand):
            return Decision(None, None, 0.0, 0.0, 0.0, 0, 0, 0, times, "covered"), cand
        arm = self.robot.arm
        if arm is None:
            # the best by gain whose approach meets neither the table nor the post (an
            # arm checks this in _approach_clear; without a check: the first maximum)
            order = np.argsort(-cand.ig, kind="stable")
            clear = self._hand_clear
            best = next((int(i) for i in order if clear is None or clear(cand.poses[i])), -1)
            times["validity"] = time.perf_counter() - t - times["candidates"]
            if best < 0:
                reason = "no-feasible-candidate"
                return Decision(None, None, 0.0, 0.0, 0.0, len(cand), 0, 0, times, reason), cand
            d = Decision(
                cand.poses[best],
                None,
                float(cand.ig[best]),
                float(cand.ig[best]),
                0.0,
                len(cand),
                len(cand),
                0,
                times,
                scores=np.asarray(cand.ig, np.float64).copy(),
            )
            return d, cand

        q0 = arm.joint_positions()
        # a palm rotation of angle a needs joint moves summing to at least a
        palm = arm.palm_pose(q0)
        min_cost = None
        if palm is not None:
            _, turn = pose_error(np.broadcast_to(palm, cand.poses.shape), cand.poses)
            min_cost = float(np.min(self.weights)) * turn
        feasible = _Feasible(cand, q0, self.weights, self._reachable, times, min_cost)
        t_plan = 0.0
        best: tuple[float, int, Trajectory, float] | None = None
        failures: dict[str, int] = {}
        planned = 0
        scores = np.full(len(cand), np.nan)
        seen_goals: list[np.ndarray] = []
        # Plans draw their seeds from their own stream: how many were planned does not
        # shift the episode's other random choices.
        plan_seeds = np.random.default_rng(int(self.rng.integers(2**63)))
        while planned < cfg.max_plans:
            # no remaining candidate can beat the best planned one
            nxt = feasible.next(floor=None if best is None else best[0])
            if nxt is None:
                break
            i, qi = nxt
            if any(np.abs(qi - g).max() < 1e-3 for g in seen_goals):
                continue
            seen_goals.append(qi)
            t = time.perf_counter()
            res = self.planner.plan(self._problem(q0, qi, int(plan_seeds.integers(2**31))))
            t_plan += time.perf_counter() - t
            planned += 1
            if not res.ok:
                failures[res.status] = failures.get(res.status, 0) + 1
                continue
            cost = res.trajectory.motion_cost(self.weights)
            score = float(cand.ig[i] - cost)
            scores[i] = score
            if best is None or score > best[0]:
                best = (score, int(i), res.trajectory, cost)
        n_ik = feasible.n_ik
        times["planning"] = t_plan
        if not feasible.n_feasible:
            return Decision(
                None, None, 0.0, 0.0, 0.0, len(cand), n_ik, 0, times, "no-feasible-candidate"
            ), cand
        if best is None:
            why = ", ".join(f"{k} x{v}" for k, v in sorted(failures.items()))
            return Decision(
                None,
                None,
                0.0,
                0.0,
                0.0,
                len(cand),
                n_ik,
                planned,
                times,
                f"planning-failed ({why})" if why else "planning-failed",
                scores,
            ), cand
        score, i, traj, cost = best
        return Decision(
            cand.poses[i],
            traj,
            score,
            float(cand.ig[i]),
            cost,
            len(cand),
            n_ik,
            planned,
            times,
            scores=scores,
        ), cand

    def _problem(self, start: np.ndarray, goal: np.ndarray, seed: int) -> PlanningProblem:
        """An arm query from ``start`` to ``goal`` for the robot's arm."""
        arm = self.robot.arm
        return PlanningProblem(
            joint_names=arm.joint_names,
            lower=arm.lower,
            upper=arm.upper,
            start=start,
            goal=goal,
            is_valid=arm.is_valid,
            time_limit=self.cfg.planner_time,
            seed=seed,
            max_checks=self.cfg.planner_checks,
            is_valid_fast=arm.is_valid_fast,
        )

    def _execute(self, trajectory: Trajectory) -> None:
        """Follow an arm trajectory, keeping the episode clock and dropping its readings."""
        self.robot.execute(trajectory)
        self.robot.take_readings()
        self._log_joints(self.robot.take_trajectory())
        self.clock += trajectory.duration

    def _log_joints(self, trajectory: Trajectory | None) -> None:
        """Record a motion's joint states (with the robot model, its link frames too) from
        the episode clock on: its times count from the motion's start, as the clock's."""
        if self.rec is not None:  # a floating hand's base_poses move it on /tf too
            self.rec.trajectory(trajectory, self.clock)

    def _reachable(
        self, poses: np.ndarray, q0: np.ndarray, times: dict[str, float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """IK of candidate palm ``poses`` (k, 4, 4) from ``q0``, and which are feasible:
        solved, collision-free and with a clear approach. Returns the solutions (k, 6),
        the IK's ok (k,) and feasible (k,); adds to ``times``' "ik" and "validity"."""
        arm = self.robot.arm
        t = time.perf_counter()
        q, ok = arm.ik(poses, seed=q0)
        times["ik"] = times.get("ik", 0.0) + time.perf_counter() - t
        t = time.perf_counter()
        idx = np.flatnonzero(ok)
        if len(idx):
            idx = idx[arm.is_valid(q[idx])]
        if len(idx):
            idx = idx[self._approach_clear(poses[idx], q[idx])]
        feasible = np.zeros(len(poses), bool)
        feasible[idx] = True
        times["validity"] = times.get("validity", 0.0) + time.perf_counter() - t
        return q, ok, feasible

    def _approach_clear(self, poses: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """Which candidates the arm can carry on from to the predicted surface without
        hitting the table or the object's support (the object itself may be touched).

        ``poses`` (k, 4, 4), ``q_start`` (k, 6): one batched IK and validity check.
        """
        arm = self.robot.arm
        end = poses.copy()
        end[:, :3, 3] += self.cfg.candidates.standoff * poses[:, :3, 2]
        q_end, ok = arm.ik(end, seed=q_start)
        clear = np.zeros(len(poses), bool)
        if ok.any():
            clear[ok] = arm.is_valid(q_end[ok], hand_object=False)
        return clear

    # -- the loop ---------------------------------------------------------------------
    def _touch(self, index: int, mode: ContactMode) -> tuple[TactileCloud, dict[str, Any]]:
        inter = mode.run(self.robot, index, self.rng)
        frame = inter.frame
        frame.time = frame.time - (frame.time.min() if len(frame) else 0.0) + self.clock
        if self.rec is not None:
            self.rec.set_palm(inter.start_pose)  # a floating hand: drawn from its start pose
        self._log_joints(inter.trajectory)
        self.clock += max(inter.duration, 1e-3)
        start = np.asarray(inter.start_pose, np.float64)
        return frame, {
            "mode": mode.name,
            **touch_fields(inter),
            "duration_s": inter.duration,
            # where the touch started and which way it approached (world, m; unit)
            "palm_position_m": start[:3, 3].tolist(),
            "approach_direction": start[:3, 2].tolist(),
        }

    def _retreat(self, tries: int = 4) -> None:
        """Back off along the palm normal so planning starts out of contact; again (up to
        ``tries`` times) while the arm is still in collision, else every plan would fail
        on its start state."""
        arm = self.robot.arm
        for _ in range(tries):
            n = self.robot.palm_pose()[:3, 2]
            self.robot.move_keeping_contact(-self.cfg.retreat * n, keep_palm_contact=False)
            self.robot.take_readings()
            back = self.robot.take_trajectory()
            self._log_joints(back)
            self.clock += back.duration
            if arm is None or arm.is_valid(arm.joint_positions()[None])[0]:
                return
        self._escape()

    def _escape(self, radii: Sequence[float] = (0.02, 0.05, 0.1, 0.2, 0.4)) -> bool:
        """Jog the arm out of a collision that backing off did not clear.

        A planner cannot start inside an obstacle (every query would fail on its start
        state, and the episode would end there): sample joint configurations in growing
        boxes around the current one and move straight to the nearest valid one, as an
        operator jogging the arm would. Returns whether the arm is free now.
        """
        from ..planning import time_parametrize

        arm = self.robot.arm
        q0 = arm.joint_positions()
        rng = np.random.default_rng(int(self.rng.integers(2**63)))
        for r in radii:
            q = np.clip(q0 + rng.uniform(-r, r, (64, len(q0))), arm.lower, arm.upper)
            ok = arm.is_valid(q)
            if ok.any():
                free = q[ok]
                goal = free[int(np.argmin(np.abs(free - q0).max(axis=1)))]
                self._execute(time_parametrize(arm.joint_names, np.stack([q0, goal])))
                return True
        return False

    def _go_to(self, pose: np.ndarray) -> bool:
        """Move the palm to a new start pose: planned with the arm, at once without one.

        Returns False when the pose has no valid IK solution or no plan reaches it.
        """
        arm = self.robot.arm
        if arm is None:
            self.robot.reset_palm_pose(pose)
            return True
        try:
            goal = arm.valid_ik(pose)
        except ExecutionError:
            return False
        res = self.planner.plan(
            self._problem(arm.joint_positions(), goal, int(self.rng.integers(2**31)))
        )
        if not res.ok:
            return False
        self._execute(res.trajectory)
        return True

    def run(
        self, start_pose: np.ndarray, fallback_poses: Sequence[np.ndarray] = ()
    ) -> EpisodeResult:
        """Explore from ``start_pose``; while the contacts are too few to complete (a first
        touch that grazed one or two taxels), touch again from the next of
        ``fallback_poses``."""
        from ..geometry.metrics import (
            chamfer_distance,
            contact_volume,
            dense_chamfer,
            fscore,
            normalized_chamfer,
        )

        cfg = self.cfg
        t_start = time.perf_counter()
        conv = cfg.convergence()
        dense_gt = self._dense_ground_truth()
        completion_seed = int(self.rng.integers(2**31))
        self.robot.reset_palm_pose(start_pose)
        if self.rec is not None:
            self.rec.robot_of(self.robot, self.clock)  # link meshes once, frames per step
        # A selecting mode (adaptive) names the concrete mode of each touch.
        episode_mode = self.modes[self.mode]
        next_mode = episode_mode.select(self.robot.gripper, None, None, None)
        cloud = TactileCloud()
        rows: list[dict[str, Any]] = []
        belief: Belief | None = None
        stop = "max-interactions"
        pose = start_pose
        fallbacks = [np.asarray(p, np.float64) for p in fallback_poses]
        decision: Decision | None = None
        for index in range(cfg.max_interactions):
            t0 = time.perf_counter()
            frame, info = self._touch(index, next_mode)
            if not len(frame) and decision is not None:
                self.missed.append(self._missed_segment(pose, next_mode, info))
            cloud = cloud.concat(frame)
            row: dict[str, Any] = {
                "interaction": index,
                **info,
                "contacts": len(frame),
                "contact_volume_mm3": contact_volume(frame.points) * 1e9 if len(frame) else 0.0,
                "total_contacts": len(cloud),
                # the paper's measure: the accumulated cloud voxelised at 1 mm
                "cloud_volume_mm3": contact_volume(cloud.points) * 1e9 if len(cloud) else 0.0,
            }
            if decision is not None:
                row.update(
                    {
                        "score": decision.score,
                        "ig": decision.ig,
                        "motion_cost": decision.motion_cost,
                        "candidates": decision.candidates,
                        "ik_ok": decision.ik_ok,
                        "planned": decision.planned,
                        **{f"time_{k}_s": v for k, v in decision.times.items()},
                    }
                )
            t = time.perf_counter()
            try:
                if not len(cloud):
                    raise InputError("nothing touched")
                # The same sampling noise for every belief of the episode: the change
                # between consecutive beliefs then comes from new contacts, not from
                # resampling.
                belief = self.completer.complete(
                    cloud, cfg.n_points, cfg.n_samples, np.random.default_rng(completion_seed)
                )
            except InputError as exc:
                if belief is not None:
                    raise  # a cloud that could be completed before still can
                # Too few contacts to complete: no belief to choose a touch from, so
                # start over from another initial pose.
                row["completion_error"] = str(exc)
                row["wall_time_s"] = time.perf_counter() - t0
                rows.append(row)
                self._emit(row, pose, frame, None, cloud, None)
                stop = "no-contact" if not len(cloud) else "too-few-contacts"
                if self.robot.arm is not None:
                    self._retreat()
                while fallbacks and not self._go_to(fallbacks[0]):
                    fallbacks.pop(0)
                if not fallbacks or index == cfg.max_interactions - 1:
                    break
                pose = fallbacks.pop(0)
                stop = "max-interactions"
                continue
            row["time_completion_s"] = time.perf_counter() - t
            if self.gt is not None:
                row["chamfer_mm"] = 1000.0 * chamfer_distance(belief.points, self.gt)
                row["chamfer_norm"] = normalized_chamfer(belief.points, self.gt)
                row["fscore"] = fscore(belief.points, self.gt, 0.005)[0]
            if dense_gt is not None:
                row.update(dense_chamfer(belief.points, dense_gt, cloud.points))
            # A touch that measured nothing leaves the belief as it was, and one of a
            # few contacts hardly moves it: neither is evidence of convergence, so its
            # belief does not count towards the K beliefs.
            counted = conv.counts(len(frame))
            converged = conv.update(belief.points, len(frame))
            row["convergence_counted"] = counted
            changed = bool(conv.history) and counted
            row["belief_change_mm"] = 1000.0 * conv.history[-1] if changed else None
            if changed and conv.rule == "relative":
                row["belief_change_above_floor_mm"] = 1000.0 * conv.above_floor[-1]
                row["convergence_threshold_mm"] = 1000.0 * conv.thresholds[-1]
            if converged:
                row["wall_time_s"] = time.perf_counter() - t0
                rows.append(row)
                self._emit(row, pose, frame, belief, cloud, None)
                stop = "converged"
                break
            if index == cfg.max_interactions - 1:
                row["wall_time_s"] = time.perf_counter() - t0
                rows.append(row)
                self._emit(row, pose, frame, belief, cloud, None)
                break
            if self.robot.arm is not None:
                self._retreat()
            decision, cand = self.decide(belief, cloud)
            row["decision_s"] = sum(decision.times.values())
            row["wall_time_s"] = time.perf_counter() - t0
            rows.append(row)
            self._emit(row, pose, frame, belief, cloud, cand, decision)
            if decision.pose is None:
                stop = decision.reason
                break
            pose = decision.pose
            if decision.trajectory is not None:
                self._execute(decision.trajectory)
            else:
                self.robot.reset_palm_pose(pose)
            target = pose[:3, 3] + cfg.candidates.standoff * pose[:3, 2]
            next_mode = episode_mode.select(self.robot.gripper, belief, target, -pose[:3, 2])
        return EpisodeResult(
            rows,
            belief,
            cloud,
            stop,
            stop == "converged",
            time.perf_counter() - t_start,
            _config_dict(cfg),
        )

    def _missed_segment(
        self, pose: np.ndarray, mode: ContactMode, info: dict[str, Any]
    ) -> np.ndarray:
        """(2, 3) float64: the free space an empty touch aimed from ``pose`` showed.

        An approach that ran its whole ``approach_distance`` without touching (status
        "no-contact") swept the line from where it started: the belief's surface
        anywhere along it is wrong, and aiming a little beside the missed target would
        miss again. Any other empty touch (only a link without taxels met the object,
        the arm could not follow) only rules out its target.
        """
        target = pose[:3, 3] + self.cfg.candidates.standoff * pose[:3, 2]
        if info.get("approach_status") != "no-contact":
            return np.stack([target, target])
        start = np.asarray(info.get("palm_position_m", pose[:3, 3]), np.float64)
        d = np.asarray(info.get("approach_direction", pose[:3, 2]), np.float64)
        return np.stack([start, start + float(mode.approach_distance) * d])

    def _dense_ground_truth(self) -> np.ndarray | None:
        """The simulator's object sampled with DENSE_GT_POINTS points (None without a
        ground truth or a shape to sample), from its own seed: the episode's draws stay
        as they were."""
        shape = getattr(self.robot, "shape", None)
        if self.gt is None or not hasattr(shape, "sample_surface"):
            return None
        return np.asarray(
            shape.sample_surface(DENSE_GT_POINTS, np.random.default_rng(20_000))[0], np.float64
        )

    def _emit(self, row, pose, frame, belief, cloud, cand, decision=None) -> None:
        if self.rec is not None:
            t = self.clock
            self.rec.transform(t, pose, "palm_start")
            if len(frame):
                self.rec.contacts(t, frame)
                self.rec.touch_contacts(t, row["interaction"], frame.points)
            self.rec.contacts(t, cloud, topic="/cloud")
            if belief is not None:
                n = len(belief.points)
                self.rec.points(
                    t, belief.points, "/belief", interaction=np.full(n, row["interaction"])
                )
            if cand is not None and len(cand):
                extra = {"ig": cand.ig}
                if decision is not None and decision.scores is not None:
                    extra["score"] = decision.scores
                    if decision.pose is not None:  # the one executed next
                        same = np.isclose(cand.poses, decision.pose).all(axis=(1, 2))
                        extra["chosen"] = same.astype(np.float64)
                self.rec.points(t, cand.targets, "/candidates", **extra)
            self.rec.metrics(
                t, row["interaction"], **{k: v for k, v in row.items() if k != "interaction"}
            )
            self.rec.flush()
        if self.on_interaction is not None:
            self.on_interaction(row)


def segment_distances(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance (m) from each point to each segment.

    Parameters
    ----------
    points : (n, 3) float64
    segments : (k, 2, 3) float64
        Start and end of each segment; equal ends make it a point.

    Returns
    -------
    distances : (n, k) float64
    """
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    length2 = np.einsum("kj,kj->k", ab, ab)
    ap = points[:, None, :] - a[None]
    t = np.einsum("nkj,kj->nk", ap, ab) / np.maximum(length2, 1e-30)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[None], axis=2)


def _config_dict(cfg: ExploreConfig) -> dict[str, Any]:
    d = asdict(cfg)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def start_pose_for_trial(shape: Any, trial: int, standoff: float = 0.04) -> np.ndarray:
    """The benchmark's five initial robot poses: one from above, four from the sides.

    Trial 0 comes from straight above; trials 1-4 from 45 deg elevation at azimuths
    180, 90, -90 and 135 deg (the robot stands at the origin, the object at +x).
    """
    from ..sim.scene import facing_pose

    dirs = [(0.0, 0.0, 1.0)]
    for az in (180.0, 90.0, -90.0, 135.0):
        a = np.deg2rad(az)
        dirs.append((np.cos(a) * 0.7071, np.sin(a) * 0.7071, 0.7071))
    d = np.array(dirs[trial % len(dirs)])
    return facing_pose(shape, d, standoff, yaw=np.pi / 2 if trial else 0.0)
