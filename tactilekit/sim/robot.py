"""``SimRobot``: the :class:`tactilekit.interfaces.Robot` and
:class:`~tactilekit.interfaces.Arm` contracts on a pybullet world.

The facade: it checks its inputs, runs a motion of :mod:`.force_control` and records a
tactile reading (:mod:`.sensing`) and the joints after every step of it, keeps the
simulated clock and :attr:`SimRobot.status`, and answers the explorer's arm questions
(:class:`SimArm`: IK with :mod:`tactilekit.kinematics`, validity with :mod:`.collision`).
A motion that cannot go on stops with :attr:`SimRobot.status` set (or raises
:class:`~tactilekit.errors.ExecutionError` when ``strict``). Nothing ever teleports
except :meth:`SimRobot.reset_palm_pose` and :meth:`SimRobot.set_arm`, which are not
recorded.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ExecutionError, InputError, UnknownNameError
from ..interfaces import Arm, Robot
from ..sensor_model import SensorModel
from ..types import TactileCloud, TactileFrame, Trajectory
from . import collision
from .arm import configurations
from .force_control import ForceControl, Motion, Outcome
from .sensing import SATURATION_DEPTH, SKIN_DEPTH, TaxelSensor
from .world import World, _moved

if TYPE_CHECKING:
    from .spheres import SphereModel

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


class SimArm(Arm):
    """The UR5e of a :class:`World` as the explorer plans with it.

    Attributes
    ----------
    kinematics : tactilekit.kinematics.ArmKinematics
        Batched FK/IK of this gripper's palm.
    """

    def __init__(self, world: World):
        from ..kinematics import ArmKinematics

        if world.arm is None:
            raise InputError("this world's gripper is floating; it has no arm")
        self.world = world
        self.kinematics = ArmKinematics.for_gripper(world.gripper, world.arm_spec)
        #: the arm's :class:`~tactilekit.arms.ArmSpec` and URDF (for the recording's model)
        self.spec = world.arm_spec
        self.urdf_path = self.spec.urdf_path()
        self.joint_names = tuple(world.arm.joint_names)
        self.lower = self.kinematics.lower.copy()
        self.upper = self.kinematics.upper.copy()
        self._spheres = None
        #: (hand_object, margin, fingers) and the states the last is_valid_fast call
        #: rejected (their bytes): is_valid does not ask the sphere model about them again
        self._fast_rejected: tuple[tuple, frozenset[bytes]] = ((), frozenset())

    def joint_positions(self) -> np.ndarray:
        """(6,) float64: the arm's joints now, rad."""
        return self.world.arm.q.copy()

    def ik(
        self, palm_poses: np.ndarray, seed: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Batched palm IK (:meth:`ArmKinematics.ik`): seeded local solve, then multi-start."""
        return self.kinematics.ik(palm_poses, seed=seed)

    def palm_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """The palm's pose (4, 4) at ``q`` (now when omitted), from the batched FK."""
        return self.kinematics.palm_fk(self.joint_positions() if q is None else q)[0]

    def ik_branches(self, palm_pose: np.ndarray) -> np.ndarray:
        """The distinct solutions 64 random starts find for one palm pose (4, 4)."""
        return self.kinematics.ik_candidates(palm_pose, num_retries=64)

    def is_valid(
        self,
        q: np.ndarray,
        hand_object: bool = True,
        margin: float = 0.0,
        *,
        screened: bool = False,
    ) -> np.ndarray:
        """(k,) bool for ``q : (k, 6)``: :func:`tactilekit.sim.collision.is_valid`'s
        answers; ``margin`` (m) counts near misses as collisions. The sphere model
        clears what it can first, pybullet checks only the rest.

        ``screened=True``: the caller has just had these states rejected by
        :meth:`is_valid_fast` (same ``hand_object`` and ``margin``), so the sphere model
        would clear none of them and is not asked again; pybullet checks them all. The
        answers are the same either way (the model only ever clears free states); only
        the work differs, and a state the model would clear costs pybullet's check
        instead of the model's."""
        # an arm without a sphere fit (spec.sphere_model False) is checked exactly
        screen = self.spheres if self.world.arm.spec.sphere_model and not screened else None
        if screen is not None and self._fast_rejected[1]:
            # A planner asks is_valid about the states is_valid_fast has just rejected
            # (the ompl planner through PlanningProblem.is_valid, which takes no flag):
            # the model would reject them again, so it is not asked (a sixth of the
            # exact check's time; issue 14). Skipping the screen changes no answer.
            key, rejected = self._fast_rejected
            if key == self._fast_key(hand_object, margin):
                Q = configurations(q, self.world.arm.dof)
                if all(row.tobytes() in rejected for row in Q):
                    screen = None
        return collision.is_valid(self.world, q, margin, hand_object, screen=screen)

    def _fast_key(self, hand_object: bool, margin: float) -> tuple:
        # the fingers change the gripper's spheres, so the model's answers
        return (bool(hand_object), float(margin), self.world.hand_q.tobytes())

    def is_valid_fast(
        self, q: np.ndarray, hand_object: bool = True, margin: float = 0.0
    ) -> np.ndarray:
        """(k,) bool: the sphere model alone (:class:`tactilekit.sim.spheres.SphereModel`),
        about 10x faster than :meth:`is_valid`; conservative, so it may reject a free
        configuration near an obstacle (within a few mm), never accept a colliding one.
        An arm without a sphere fit gets :meth:`is_valid` (exact pybullet).

        The states it rejects are remembered until the next call: :meth:`is_valid` asked
        about only those checks them with pybullet alone, as with ``screened=True``."""
        if not self.world.arm.spec.sphere_model:
            return self.is_valid(q, hand_object, margin)
        ok = self.spheres.check(q, hand_object, margin)
        Q = configurations(q, self.world.arm.dof)
        self._fast_rejected = (
            self._fast_key(hand_object, margin),
            frozenset(row.tobytes() for row in Q[~ok]),
        )
        return ok

    @property
    def spheres(self) -> SphereModel:
        """The sphere model of this arm and gripper (built on first use)."""
        if self._spheres is None:
            from .spheres import SphereModel

            self._spheres = SphereModel(self.world)
        return self._spheres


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
    sensor_model : SensorModel, str or mapping, optional
        How the taxels depart from ideal sensing and whether the approach re-aims when a
        link without taxels touches (:class:`tactilekit.sensor_model.SensorModel`, a
        preset name or overrides); the ``ideal`` preset when omitted.
    rng : numpy.random.Generator, optional
        The sensor model's random draws (seed it from the episode).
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
    arm : SimArm or None
        The arm contract (None: a floating gripper).
    sensor : TaxelSensor
    control : ForceControl
        The emulated controllers the motions run on.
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
        sensor_model: SensorModel | str | Mapping[str, Any] | None = None,
        rng: np.random.Generator | None = None,
    ):
        if skin_depth <= 0:
            raise InputError(f"skin_depth must be positive, got {skin_depth}")
        self.world = world
        self.gripper = world.gripper
        self.sensor = TaxelSensor(world, skin_depth, saturation_depth, sensor_model, rng)
        self.control = ForceControl(
            world,
            self.sensor,
            skin_depth,
            linear_step,
            angular_step,
            finger_step,
            linear_speed,
            angular_speed,
            finger_speed,
            max_jump,
            max_push,
            check_arm_collisions,
        )
        self.strict = strict
        self.status = "ok"
        self.time = 0.0
        self.arm: SimArm | None = SimArm(world) if world.arm is not None else None
        arm_names = self.arm.joint_names if self.arm is not None else ()
        self.joint_names: tuple[str, ...] = tuple(arm_names) + world.hand_joints
        self._recorded_version = -1
        self._frames: list[TactileFrame] = []
        self._traj_t: list[float] = []
        self._traj_q: list[np.ndarray] = []
        self._traj_base: list[np.ndarray] = []  # a floating gripper's root link per step

    @property
    def actuation(self) -> dict[str, float]:
        """Current actuator value of each finger group, 0 open .. 1 closed."""
        return self.control.actuation

    @property
    def groups(self) -> dict[str, Any]:
        """The gripper's finger groups by name."""
        return self.control.groups

    @property
    def shape(self) -> Any:
        """The object where the simulator placed it (world frame): the ground truth a
        simulated episode is scored against. A real robot has none."""
        return self.world.shape

    # -- state -----------------------------------------------------------------------
    def palm_pose(self) -> np.ndarray:
        """(4, 4) float64: the palm frame in the world."""
        return self.control.palm_pose()

    def joint_positions(self) -> np.ndarray:
        """(j,) float64 over :attr:`joint_names`: arm joints (if any), then gripper joints."""
        hand = self.world.hand_q
        return hand if self.world.arm is None else np.concatenate([self.world.arm.q, hand])

    def reset_palm_pose(self, pose: np.ndarray) -> None:
        """Put the palm at ``pose : (4, 4)`` at once (a start pose; not recorded).

        With an arm this takes :meth:`SimArm.valid_ik` and raises ExecutionError when the
        pose is out of reach or reachable only in collision.
        """
        T = np.asarray(pose, np.float64)
        if T.shape != (4, 4):
            raise InputError(f"palm pose must be (4, 4), got {T.shape}")
        if self.arm is None:
            self.control.place_palm(T)
            return
        self.world.set_arm(self.arm.valid_ik(T))

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm at joints ``q : (j,)`` rad at once (not recorded).

        Raises
        ------
        InputError
            A floating gripper, a vector that is not j numbers (the message names the
            expected and the given length), a NaN or infinite joint, or joints outside
            the limits.
        """
        if self.world.arm is None:
            raise InputError("this robot's gripper is floating; it has no arm")
        dof = self.world.arm.dof
        try:
            q = np.asarray(q, np.float64)
        except (TypeError, ValueError):
            raise InputError(f"arm joints must be {dof} numbers, got {q!r:.60}") from None
        if q.ndim != 1 or q.size != dof:
            got = f"{q.size} value{'s' * (q.size != 1)}" if q.ndim <= 1 else f"shape {q.shape}"
            raise InputError(
                f"arm joints must be a vector of {dof} values (one per joint), got {got}"
            )
        if not np.all(np.isfinite(q)):
            raise InputError(f"arm joints must be finite, got {q.tolist()}")
        if not self.world.arm.within_limits(q):
            raise InputError(f"arm joints {np.round(q, 3).tolist()} are outside the limits")
        self.world.set_arm(q)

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
        if not w.arm.inside_limits(Q).all():
            raise InputError("trajectory leaves the arm's joint limits")
        self._begin()
        times = trajectory.times
        for i, q in enumerate(Q):
            w.set_arm(q)
            self._record(times[i] - times[i - 1] if i else 0.0)
        self.status = "ok"

    def set_actuation(self, values: Mapping[str, float]) -> None:
        """Set finger group actuators at once (not recorded), 0 open .. 1 closed."""
        for name in values:
            self._check_group(name)
        self.control.set_actuation(values)

    def _check_group(self, name: str) -> None:
        if name not in self.control.groups:
            raise UnknownNameError("finger group", name, self.control.groups)

    def close(self) -> None:
        """Close the world (its pybullet client and temporary files); idempotent."""
        self.world.close()

    def is_valid(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Deprecated: ``robot.arm.is_valid(q, margin=margin)``."""
        _moved("SimRobot.is_valid", "robot.arm.is_valid")
        return self._need_arm().is_valid(q, margin=margin)

    def valid_ik(self, T: np.ndarray) -> np.ndarray:
        """Deprecated: ``robot.arm.valid_ik(T)``."""
        _moved("SimRobot.valid_ik", "robot.arm.valid_ik")
        return self._need_arm().valid_ik(T)

    def _need_arm(self) -> SimArm:
        if self.arm is None:
            raise InputError("this robot's gripper is floating; it has no arm")
        return self.arm

    # -- recording ---------------------------------------------------------------------
    def _begin(self) -> None:
        # a motion's trajectory starts where the robot is: after a reset (a teleport,
        # not recorded) the next motion records its new start again
        if not self._traj_t or self.world.version != self._recorded_version:
            self._traj_t.append(self.time)
            self._traj_q.append(self.joint_positions())
            self._record_base()
            self._recorded_version = self.world.version

    def _record_base(self) -> None:
        # a floating hand's joints do not place it: keep its root link with every step
        if self.world.arm is None:
            self._traj_base.append(self.world.hand_base.copy())

    def _record(self, dt: float) -> None:
        self.time += max(float(dt), 0.0)
        self._frames.append(self.sensor.read(self.time))
        self._traj_t.append(self.time)
        self._traj_q.append(self.joint_positions())
        self._record_base()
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
        """Joint positions (arm, then gripper) at every step since the last call; a
        floating gripper's root link pose at each step too (``base_poses``)."""
        t, q, base = self._traj_t, self._traj_q, self._traj_base
        self._traj_t, self._traj_q, self._traj_base = [], [], []
        pos = np.array(q) if q else np.zeros((0, len(self.joint_names)))
        poses = None
        if self.world.arm is None:
            poses = np.array(base) if base else np.zeros((0, 4, 4))
        return Trajectory(self.joint_names, pos, np.array(t, np.float64), poses)

    def _run(self, motion: Motion) -> Outcome:
        """Run a motion from where the robot is, recording after each of its steps; set
        :attr:`status` from how it ended (failing, or raising when ``strict``)."""
        self._begin()
        while True:
            try:
                dt = next(motion)
            except StopIteration as stop:
                outcome: Outcome = stop.value
                break
            self._record(dt)
        self.status = outcome.status
        if outcome.failure is not None:
            if self.strict:
                raise ExecutionError(outcome.failure)
            log.info("motion stopped: %s", outcome.failure)
        return outcome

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
        self.sensor.begin_touch()  # every touch starts with an approach
        return self._run(self.control.approach(d, max_distance)).travelled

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
        names = list(self.control.groups) if groups is None else list(groups)
        for n in names:
            self._check_group(n)
        self._run(self.control.close(names))
        return {n: self.actuation[n] for n in names}

    def open_hand(self) -> None:
        """Open every finger group fully, in steps, recording a reading at each."""
        self._run(self.control.open())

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
        self.sensor.begin_motion()
        try:
            self._run(self.control.move(t, axis, angle, pivot, curl, keep_palm_contact))
        finally:
            self.sensor.end_motion()
