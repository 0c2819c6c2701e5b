"""``SimRobot``: the :class:`tactilekit.interfaces.Robot` primitives on a pybullet world.

Motions are kinematic: every step sets a pose, then asks the object's SDF (taxels) and
pybullet (gripper links, table) how far things are. Force and torque control are
emulated with distances instead of forces (see ``docs/simulator.md``):

* the *effective clearance* of a set of taxels and links is
  ``min(sdf at the taxels, pybullet distance of the links + skin_depth)``: a taxel is
  in contact when its SDF is below the skin depth, and a rigid link may press up to one
  skin depth into the object (the compliance of skin and object; contact between two
  taxels is then still felt by the taxels nearby). *Contact* means
  ``clearance < skin_depth``, *too deep* means ``clearance < 0`` (a taxel inside the
  object, or a link more than a skin depth in). Controlled motions keep the clearance
  in the band ``[0, skin_depth)``. The table counts like the object, without taxels.
* approach: conservative advancement along the direction (a rigid translation by ``s``
  changes every distance by at most ``s``, so jumping by ``clearance - skin/2`` can never
  pass through the surface), capped at ``max_jump``; the last steps are sub-millimetre.
* closing (torque-limited): each finger group steps its actuator on its own; a step that
  would push the finger inside the object is bisected back to the first touching value.
* move keeping contact (hybrid force/position control): the commanded motion runs in
  steps of at most ``linear_step`` / ``angular_step``; after each step the palm is
  corrected along its normal so the deepest contact is back in the band (back off when
  too deep, push in up to ``max_push`` when contact was lost). Along a commanded
  translation that is (nearly) the palm normal itself (retracting) the normal is
  position-controlled, so only backing off applies.

With an arm every Cartesian step is a damped least-squares IK step seeded from the
current joints; a step that does not converge, leaves the joint limits, jumps the joints
(a singularity) or collides the arm stops the motion with :attr:`SimRobot.status` set
(or raises :class:`~tactilekit.errors.ExecutionError` when ``strict``). Nothing ever
teleports.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping

import numpy as np

from ..errors import ExecutionError, InputError, UnknownNameError
from ..interfaces import Robot
from ..types import TactileCloud, TactileFrame, Trajectory
from ._math import rotation_about
from .sensing import SATURATION_DEPTH, SKIN_DEPTH, TaxelSensor
from .world import World

log = logging.getLogger(__name__)

#: Default motion speeds: palm 5 cm/s, 0.5 rad/s, a finger closes fully in 1 s.
LINEAR_SPEED = 0.05
ANGULAR_SPEED = 0.5
FINGER_SPEED = 1.0


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    v = np.asarray(v, np.float64).reshape(-1)
    n = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if v.shape != (3,) or not np.isfinite(n) or n == 0.0:
        raise InputError(f"{what} must be a non-zero 3-vector, got {v.tolist()}")
    return v / n


def _shifted(T: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += offset
    return out


class SimRobot(Robot):
    """A tactile gripper (floating or on a UR5e) in a :class:`World`.

    Parameters
    ----------
    world : World
    skin_depth : float
        Contact band, m (taxels: ``sdf < skin_depth``).
    saturation_depth : float
        Penetration at which the pressure proxy reads 1, m.
    linear_step, angular_step : float
        Largest step of a controlled palm motion, m and rad. Readings are recorded at
        every step.
    finger_step : float
        Actuator increment while closing or opening (0..1 range).
    linear_speed, angular_speed, finger_speed : float
        Speeds that time the recorded trajectory: m/s, rad/s, actuator range per s.
    max_jump : float
        Longest single step of an approach in free space, m.
    max_push : float
        How far the force controller pushes in along the palm normal, per step, to find
        lost contact before it gives up, m.
    check_arm_collisions : bool
        Stop a motion when the arm would hit the table, the object or itself.
    strict : bool
        Raise ExecutionError instead of stopping with a status when a motion cannot be
        executed (out of reach, joint limit, singularity, arm collision).

    Attributes
    ----------
    status : str
        Outcome of the last motion: "ok", "contact", "no-contact", "table",
        "lost-contact", "unreachable", "collision".
    time : float
        Simulated time, s.
    actuation : dict str -> float
        Current actuator value of each finger group, 0 open .. 1 closed.
    """

    def __init__(
        self,
        world: World,
        skin_depth: float = SKIN_DEPTH,
        saturation_depth: float = SATURATION_DEPTH,
        linear_step: float = 1e-3,
        angular_step: float = 0.01,
        finger_step: float = 0.05,
        linear_speed: float = LINEAR_SPEED,
        angular_speed: float = ANGULAR_SPEED,
        finger_speed: float = FINGER_SPEED,
        max_jump: float = 0.02,
        max_push: float = 0.01,
        check_arm_collisions: bool = True,
        strict: bool = False,
    ):
        if skin_depth <= 0:
            raise InputError(f"skin_depth must be positive, got {skin_depth}")
        self.world = world
        self.gripper = world.gripper
        self.skin = float(skin_depth)
        self.sensor = TaxelSensor(world, skin_depth, saturation_depth)
        self.linear_step = float(linear_step)
        self.angular_step = float(angular_step)
        self.finger_step = float(finger_step)
        self.linear_speed = float(linear_speed)
        self.angular_speed = float(angular_speed)
        self.finger_speed = float(finger_speed)
        self.max_jump = float(max_jump)
        self.max_push = float(max_push)
        self.check_arm_collisions = check_arm_collisions
        self.strict = strict
        self.status = "ok"
        self.time = 0.0
        self._palm_in_root = np.asarray(self.gripper.palm_frame(), np.float64)
        self._root_in_palm = np.linalg.inv(self._palm_in_root)
        self._tool_to_palm = np.asarray(self.gripper.mount(), np.float64) @ self._palm_in_root
        self._palm_to_tool = np.linalg.inv(self._tool_to_palm)
        self.groups = {g.name: g for g in self.gripper.finger_groups()}
        self._group_links = {n: world.link_descendants(g.joints) for n, g in self.groups.items()}
        self._group_taxels = {n: self.sensor.link_mask(ls) for n, ls in self._group_links.items()}
        self._all_taxels = np.ones(len(self.sensor), bool)
        self.actuation = {n: 0.0 for n in self.groups}
        self._apply_actuation()
        arm_names = world.arm.joint_names if world.arm is not None else ()
        self.joint_names: tuple[str, ...] = tuple(arm_names) + world.hand_joints
        self._recorded_version = -1
        self._frames: list[TactileFrame] = []
        self._traj_t: list[float] = []
        self._traj_q: list[np.ndarray] = []

    # -- state -----------------------------------------------------------------------
    def palm_pose(self) -> np.ndarray:
        """(4, 4) float64: the palm frame in the world."""
        return self.world.hand_base @ self._palm_in_root

    def joint_positions(self) -> np.ndarray:
        """(j,) float64 over :attr:`joint_names`: arm joints (if any), then gripper joints."""
        arm = self.world.arm_q
        hand = self.world.hand_q
        return hand if arm is None else np.concatenate([arm, hand])

    def reset_palm_pose(self, T: np.ndarray) -> None:
        """Put the palm at ``T : (4, 4)`` at once (a start pose; not recorded).

        With an arm this solves IK seeded from the current joints and raises
        ExecutionError when the pose is out of reach.
        """
        T = np.asarray(T, np.float64)
        if T.shape != (4, 4):
            raise InputError(f"palm pose must be (4, 4), got {T.shape}")
        if self.world.arm is None:
            self.world.set_hand_base(T @ self._root_in_palm)
            return
        self.world.set_arm(self.valid_ik(T))

    def valid_ik(self, T: np.ndarray) -> np.ndarray:
        """Collision-free arm joints (6,) for the palm at ``T : (4, 4)``, nearest the
        current ones; raises ExecutionError when it is out of reach or only in collision."""
        kin = self.world.kin
        q, ok = kin.ik(T[None], seed=self.world.arm_q)
        if ok[0] and self.world.is_valid(q)[0]:
            return q[0]
        # The seeded branch collides (with the table, the object or itself): look at every
        # branch random starts find and take the valid one nearest the current joints.
        cand = kin.ik_candidates(T, num_retries=64)
        where = np.round(T[:3, 3], 3).tolist()
        if not len(cand) and not ok[0]:
            raise ExecutionError(f"palm pose at {where} m is out of the arm's reach")
        valid = cand[self.world.is_valid(cand)] if len(cand) else cand
        if not len(valid):
            raise ExecutionError(f"palm pose at {where} m is reachable only in collision")
        near = np.abs(valid - self.world.arm_q).max(axis=1)
        return valid[int(np.argmin(near))]

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm at joints ``q : (6,)`` rad at once (not recorded)."""
        if self.world.arm is None:
            raise InputError("this robot's gripper is floating; it has no arm")
        q = np.asarray(q, np.float64).reshape(6)
        if not self.world.arm.within_limits(q):
            raise InputError(f"arm joints {np.round(q, 3).tolist()} are outside the limits")
        self.world.set_arm(q)

    def is_valid(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Planner validity of arm configurations ``q : (k, 6)``: see World.is_valid."""
        return self.world.is_valid(q, margin)

    def execute(self, trajectory: Trajectory) -> None:
        """Follow a joint trajectory of the arm (a planner's answer), recording every
        waypoint with the trajectory's own timing.

        Columns other than the arm joints are ignored: the fingers follow their
        actuators. Nothing is collision-checked here (the planner did that).
        """
        w = self.world
        if w.arm is None:
            raise InputError("this robot's gripper is floating; it has no arm to execute with")
        try:
            cols = [trajectory.joint_names.index(n) for n in w.arm.joint_names]
        except ValueError:
            raise InputError(
                f"trajectory joints {list(trajectory.joint_names)} do not include all of "
                f"{list(w.arm.joint_names)}"
            ) from None
        Q = trajectory.positions[:, cols]
        if len(Q) and not np.all([w.arm.within_limits(q) for q in Q]):
            raise InputError("trajectory leaves the arm's joint limits")
        self._begin()
        times = trajectory.times
        for i, q in enumerate(Q):
            w.set_arm(q)
            self._record(times[i] - times[i - 1] if i else 0.0)
        self.status = "ok"

    def set_actuation(self, values: Mapping[str, float]) -> None:
        """Set finger group actuators at once (not recorded), 0 open .. 1 closed."""
        for name, a in values.items():
            self._check_group(name)
            self.actuation[name] = float(np.clip(a, 0.0, 1.0))
        self._apply_actuation()

    def _check_group(self, name: str) -> None:
        if name not in self.groups:
            raise UnknownNameError("finger group", name, self.groups)

    def _apply_actuation(self) -> None:
        q = {}
        for name, g in self.groups.items():
            q.update(zip(g.joints, g.joint_positions(self.actuation[name]), strict=True))
        if q:
            self.world.set_hand_joints(q)

    def _set_group(self, name: str, a: float) -> None:
        self.actuation[name] = float(np.clip(a, 0.0, 1.0))
        g = self.groups[name]
        self.world.set_hand_joints(
            dict(zip(g.joints, g.joint_positions(self.actuation[name]), strict=True))
        )

    # -- recording ---------------------------------------------------------------------
    def _begin(self) -> None:
        # a motion's trajectory starts where the robot is: after a reset (a teleport,
        # not recorded) the next motion records its new start again
        if not self._traj_t or self.world.version != self._recorded_version:
            self._traj_t.append(self.time)
            self._traj_q.append(self.joint_positions())
            self._recorded_version = self.world.version

    def _record(self, dt: float) -> None:
        self.time += max(float(dt), 0.0)
        self._frames.append(self.sensor.read(self.time))
        self._traj_t.append(self.time)
        self._traj_q.append(self.joint_positions())
        self._recorded_version = self.world.version

    def read_tactile(self) -> TactileFrame:
        """The taxels in contact now (not added to the recorded readings)."""
        return self.sensor.read(self.time)

    def take_readings(self) -> TactileCloud:
        """Every reading recorded since the last call, concatenated; then forget them."""
        frames, self._frames = self._frames, []
        frames = [f for f in frames if len(f)]
        if not frames:
            return TactileCloud()
        n = [len(f) for f in frames]
        return TactileCloud(
            points=np.concatenate([f.points for f in frames]),
            normals=np.concatenate([f.normals for f in frames]),
            pressure=np.concatenate([f.pressure for f in frames]),
            sensor_ids=np.concatenate([f.sensor_ids for f in frames]),
            taxel_ids=np.concatenate([f.taxel_ids for f in frames]),
            interaction=np.concatenate(
                [np.full(k, f.interaction, np.int32) for k, f in zip(n, frames, strict=True)]
            ),
            time=np.concatenate([np.full(k, f.time) for k, f in zip(n, frames, strict=True)]),
        )

    def take_trajectory(self) -> Trajectory:
        """Joint positions (arm, then gripper) at every step since the last call."""
        t, q = self._traj_t, self._traj_q
        self._traj_t, self._traj_q = [], []
        pos = np.array(q) if q else np.zeros((0, len(self.joint_names)))
        return Trajectory(self.joint_names, pos, np.array(t, np.float64))

    # -- distances ---------------------------------------------------------------------
    def _clearance(
        self, links: set[int] | None = None, taxels: np.ndarray | None = None, reach: float = 0.0
    ) -> tuple[float, float]:
        """Effective clearance of the chosen taxels and links to the object and the table.

        ``min(taxel sdf, link distance + skin)``: taxels touch when this is below the skin
        depth, and the rigid links may press up to one skin depth into the object (the
        compliance of skin and object) before it goes negative. Distances beyond
        ``reach`` may be reported as that bound or more. Both values are m.
        """
        mask = self._all_taxels if taxels is None else taxels
        sdf = self.sensor.sdf()
        obj = float(sdf[mask].min()) if mask.any() else math.inf
        w = self.world
        for link, d in w.hand_distances(w.object_id, reach).items():
            if links is None or link in links:
                obj = min(obj, d + self.skin)
        table = math.inf
        for link, d in w.hand_distances(w.table_id, reach).items():
            if links is None or link in links:
                table = min(table, d + self.skin)
        return obj, table

    def _fail(self, status: str, message: str) -> None:
        self.status = status
        if self.strict:
            raise ExecutionError(message)
        log.info("motion stopped: %s", message)

    def _move_palm(self, P: np.ndarray) -> str | None:
        """Move the palm to ``P`` by one small Cartesian step; None or why it cannot."""
        w = self.world
        if w.arm is None:
            w.set_hand_base(P @ self._root_in_palm)
            return None
        q0 = w.arm.q.copy()
        q, ok = w.arm.solve_dls(P @ self._palm_to_tool)
        if not ok:
            return "unreachable"
        if np.abs(q - q0).max() > 0.3:  # a joint flip means a singularity, not a step
            return "unreachable"
        w.set_arm(q)
        if self.check_arm_collisions:
            hits = [h for h in w.collisions(hand_object=False) if h != "hand-table"]
            if hits:
                w.set_arm(q0)
                return "collision"
        return None

    # -- primitives ----------------------------------------------------------------------
    def approach_until_contact(self, direction: np.ndarray, max_distance: float) -> float | None:
        """Move the palm along ``direction`` (world, (3,)) until a taxel or link touches.

        Returns the distance travelled, m, or None when nothing was touched within
        ``max_distance``, when the gripper reached the table first (status "table") or
        when the arm could not follow (status "unreachable" / "collision").
        """
        d = _unit(direction, "approach direction")
        if not max_distance >= 0:
            raise InputError(f"max_distance must be >= 0, got {max_distance}")
        self._begin()
        travelled = 0.0
        half = self.skin / 2
        while True:
            obj, table = self._clearance(reach=self.max_jump)
            if obj < self.skin:
                self.status = "contact"
                return travelled
            if table < self.skin:
                self.status = "table"
                return None
            remaining = max_distance - travelled
            if remaining <= 1e-12:
                self.status = "no-contact"
                return None
            s = min(obj - half, table - half, self.max_jump, remaining)
            why = self._move_palm(_shifted(self.palm_pose(), s * d))
            if why is not None:
                self._fail(why, f"approach stopped after {travelled:.4f} m: {why}")
                return None
            travelled += s
            self._record(s / self.linear_speed)

    def close_until_contact(self, groups: list[str] | None = None) -> dict[str, float]:
        """Close each finger group on its own until it touches, stalls or is fully closed.

        A group stops at the first actuator value where one of its taxels or links is
        within the skin depth of the object or the table; a step that would take it
        inside (torque limit) is bisected back. All groups move in lockstep; a reading is
        recorded at every step.

        Returns
        -------
        dict group name -> actuator value it stopped at (0 open .. 1 closed)
        """
        names = list(self.groups) if groups is None else list(groups)
        for n in names:
            self._check_group(n)
        self._begin()
        active = [n for n in names if self.actuation[n] < 1.0 and not self._touching(n)]
        while active:
            moved = 0.0
            for n in list(active):
                a0 = self.actuation[n]
                self._close_step(n, a0, min(1.0, a0 + self.finger_step))
                moved = max(moved, self.actuation[n] - a0)
                if self.actuation[n] >= 1.0 or self._touching(n) or self.actuation[n] == a0:
                    active.remove(n)
            self._record(moved / self.finger_speed)
        self.status = "ok"
        return {n: self.actuation[n] for n in names}

    def _group_clearance(self, name: str) -> float:
        obj, table = self._clearance(self._group_links[name], self._group_taxels[name])
        return min(obj, table)

    def _touching(self, name: str) -> bool:
        return self._group_clearance(name) < self.skin

    def _close_step(self, name: str, a0: float, a1: float) -> None:
        """Try actuator ``a1``; if the finger would go inside, bisect back toward ``a0``."""
        self._set_group(name, a1)
        if self._group_clearance(name) >= 0.0:
            return
        lo, hi = a0, a1  # clearance(lo) >= 0 > clearance(hi)
        for _ in range(16):
            mid = (lo + hi) / 2
            self._set_group(name, mid)
            c = self._group_clearance(name)
            if c < 0.0:
                hi = mid
            elif c >= self.skin:
                lo = mid
            else:
                return
        self._set_group(name, lo)

    def _yield_group(self, name: str) -> None:
        """Open a finger that the arm pushed inside the object until it is outside again."""
        if self._group_clearance(name) >= 0.0:
            return
        hi = self.actuation[name]
        lo = hi
        while lo > 0.0:  # find an opening value that is clear
            lo = max(0.0, lo - self.finger_step)
            self._set_group(name, lo)
            if self._group_clearance(name) >= 0.0:
                break
        for _ in range(12):  # then come back to the touching value
            mid = (lo + hi) / 2
            self._set_group(name, mid)
            if self._group_clearance(name) < 0.0:
                hi = mid
            else:
                lo = mid
        self._set_group(name, lo)

    def open_hand(self) -> None:
        """Open every finger group fully, in steps, recording a reading at each."""
        self._begin()
        start = dict(self.actuation)
        top = max(start.values(), default=0.0)
        n = math.ceil(top / self.finger_step - 1e-9) if top > 0 else 0
        for i in range(1, n + 1):
            for g, a in start.items():
                self.actuation[g] = a * (1.0 - i / n)
            self._apply_actuation()
            self._record(top / n / self.finger_speed)
        self.status = "ok"

    def move_keeping_contact(
        self,
        translation: np.ndarray,
        rotation_axis: np.ndarray | None = None,
        angle: float = 0.0,
        pivot: np.ndarray | None = None,
        close_groups: list[str] | None = None,
        keep_palm_contact: bool = True,
    ) -> None:
        """Move and/or rotate the palm while keeping light contact (force control).

        Parameters
        ----------
        translation : (3,) float64
            Total palm displacement in the world, m.
        rotation_axis : (3,) float64, optional
            World axis of the rotation (needed when ``angle`` is not 0).
        angle : float
            Total rotation, rad, right-handed about ``rotation_axis``.
        pivot : (3,) float64, optional
            A point on the rotation axis at the start, world, m (moves along with the
            translation); the palm origin when omitted.
        close_groups : list of str, optional
            Finger groups that keep curling until they touch at every step (and yield
            when pushed inside): the grazing behaviour.
        keep_palm_contact : bool
            Push the palm back onto the surface when contact is lost. False (grazing:
            the palm retracts) only backs off when too deep, never pushes in.

        Sets :attr:`status`: "ok"; "lost-contact" when some steps ended without
        contact; "unreachable" / "collision" / "table" when the motion had to stop.
        """
        t = np.asarray(translation, np.float64).reshape(3)
        angle = float(angle)
        if angle != 0.0:
            if rotation_axis is None:
                raise InputError("a rotation needs rotation_axis")
            axis = _unit(rotation_axis, "rotation axis")
        else:
            axis = np.array([0.0, 0.0, 1.0])
        curl = list(close_groups or [])
        for n in curl:
            self._check_group(n)
        P0 = self.palm_pose()
        piv = P0[:3, 3].copy() if pivot is None else np.asarray(pivot, np.float64).reshape(3)
        tl = float(np.linalg.norm(t))
        steps = max(
            1,
            math.ceil(tl / self.linear_step - 1e-9),
            math.ceil(abs(angle) / self.angular_step - 1e-9),
        )
        u = t / tl if tl > 0 else None
        self._begin()
        self.status = "ok"
        lost = 0
        for i in range(steps):
            D = rotation_about(axis, angle / steps, piv + t * (i / steps))
            D[:3, 3] += t / steps
            why = self._move_palm(D @ self.palm_pose())
            if why is not None:
                self._fail(why, f"move stopped at step {i} of {steps}: {why}")
                return
            for n in curl:
                self._yield_group(n)
                while self.actuation[n] < 1.0 and not self._touching(n):
                    a = self.actuation[n]
                    self._close_step(n, a, min(1.0, a + self.finger_step))
                    if self.actuation[n] == a:
                        break
            corrected, in_contact = self._regulate(u, push_in=keep_palm_contact)
            if self._clearance(reach=self.skin)[1] < 0.0:
                self._fail("table", f"move stopped at step {i} of {steps}: gripper at the table")
                return
            lost += not in_contact
            self._record(
                max(tl / steps / self.linear_speed, abs(angle) / steps / self.angular_speed)
                + corrected / self.linear_speed
            )
        if lost:
            self.status = "lost-contact"

    def _regulate(
        self, u: np.ndarray | None, iterations: int = 30, push_in: bool = True
    ) -> tuple[float, bool]:
        """Correct the palm along its normal so the deepest contact is in the skin band.

        Returns the distance moved (m) and whether the step ends in contact.
        """
        n = self.palm_pose()[:3, 2]
        push = push_in
        if u is not None and np.linalg.norm(n - (n @ u) * u) < 0.5:
            push = False  # retracting along the normal: that axis is position-controlled
        half = self.skin / 2
        start = self.palm_pose()
        moved = 0.0
        pushed = 0.0
        backed = 0.0
        for _ in range(iterations):
            obj, table = self._clearance(reach=self.max_push)
            if 0.0 <= obj < self.skin:
                return moved, True
            if obj < 0.0:
                if backed >= self.max_push - 1e-12:
                    break  # backing off does not free it (a finger caught elsewhere)
                s = obj - half  # back off: moving by |s| raises the clearance by at most |s|
                backed -= s
            else:
                if not push or pushed >= self.max_push - 1e-12:
                    break
                s = min(obj - half, self.max_push - pushed, table - half)
                if s <= 0:
                    break
                pushed += s
            if self._move_palm(_shifted(self.palm_pose(), s * n)) is not None:
                break
            moved += abs(s)
        obj, _ = self._clearance(reach=self.skin)
        if obj >= self.skin and pushed > 0:
            # nothing to push against within max_push: give the push back
            if self._move_palm(start) is None:
                moved += pushed
        return moved, obj < self.skin
