"""The scene: a pybullet DIRECT world with table, object, tactile hand, optionally an arm.

Layout (see ``docs/simulator.md``): the world frame is the robot base frame, z up. A
table whose top surface is the plane z = 0 spans the robot's workspace; the object rests
on it in front of the robot (its frame centred at ``object_position``, default
x = 0.5 m, y = 0, lifted so its lowest point touches z = 0). The gripper is loaded from
its URDF text as its own fixed-base body and *placed*: in arm mode its root link is put at
``FK(tool0) @ arm.flange @ gripper.mount()`` every time the arm moves (``mount()`` read
once, when the world is built; two bodies rather than one merged URDF, so any gripper
plugin works unchanged and floating and arm modes share all code); in floating mode its
root link is put directly where asked.

Nothing is ever simulated dynamically: poses are set kinematically and pybullet answers
distance queries (:mod:`.collision`). Every call names this world's own client id, so
several worlds can coexist in one process. The GUI is never used. The object's body
comes from :mod:`.objects`, the arm's from :mod:`.arm` (any :class:`~tactilekit.arms.ArmSpec`,
the UR5e by default; the arm's spec also says where the object and the table go).
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import arms as _arms
from ..errors import ExecutionError, InputError
from ..interfaces import Gripper
from ..transforms import pose_from_quat, rows_to_quat
from ._pb import p, quiet_stdout
from .objects import object_body, place, primitive_of  # noqa: F401  (old import path)

#: Default object position on the table (x, y), m: in front of the robot, well in reach.
#: Default table top extent (x, y), m, and its centre: covers the arm's reach in front.
#: (The UR5e's; an arm spec may set its own.)
DEFAULT_OBJECT_XY = _arms.DEFAULT_OBJECT_XY
DEFAULT_TABLE_SIZE = _arms.DEFAULT_TABLE_SIZE
DEFAULT_TABLE_CENTRE = _arms.DEFAULT_TABLE_CENTRE
TABLE_THICKNESS = 0.05
#: Radius of the post an object can stand on (``pedestal``), m.
POST_RADIUS = 0.008
#: pybullet flags of every gripper URDF load. Without URDF_USE_IMPLICIT_CYLINDER pybullet
#: turns URDF cylinders into convex hulls that, margin 0 or not, stand about 1 mm
#: proud of the true surface: the RH56 fingertip taxels were 0.96-1.0 mm inside their
#: own link, which touched the object before they could (measured, issue 10).
GRIPPER_URDF_FLAGS = p.URDF_USE_IMPLICIT_CYLINDER


def load_gripper(gripper: Gripper, client: int, directory: str | Path) -> int:
    """Load ``gripper.urdf()`` as a fixed-base pybullet body; the one gripper loader.

    The simulator and the gripper tests both load through here, so the tests check the
    geometry the simulator touches with. Every link's collision margin is 0: Bullet
    pads convex shapes with a margin that would make a link touch early.

    Parameters
    ----------
    gripper : Gripper
    client : int
        pybullet client id.
    directory : str or Path
        Where the URDF text is written (pybullet loads files only).

    Returns
    -------
    body : int
        pybullet body id.

    Raises
    ------
    ExecutionError
        pybullet cannot load the URDF.
    """
    path = Path(directory) / f"{gripper.name or 'gripper'}.urdf"
    path.write_text(gripper.urdf())
    try:
        with quiet_stdout():
            body = p.loadURDF(
                str(path), useFixedBase=True, flags=GRIPPER_URDF_FLAGS, physicsClientId=client
            )
    except p.error as exc:
        raise ExecutionError(
            f"pybullet cannot load gripper {gripper.name!r}'s URDF: {exc}"
        ) from None
    for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
        p.changeDynamics(body, link, collisionMargin=0.0, physicsClientId=client)
    return body


def _moved(old: str, new: str) -> None:
    warnings.warn(
        f"{old} is deprecated and goes in the next version; use {new}",
        DeprecationWarning,
        stacklevel=3,
    )


class World:
    """Table, object and gripper (floating or on an arm) in a pybullet DIRECT client.

    Parameters
    ----------
    shape : geometry shape
        The object, in its own frame (``sdf``, ``normals_at``, ``to_mesh``, ``bounds``,
        ``with_pose``). It is placed with ``shape.with_pose(...)``; the placed shape is
        :attr:`shape`.
    gripper : Gripper
    arm : bool, str or ArmSpec
        The arm the gripper is mounted on, at the world origin: True (the UR5e), an arm
        name (``tactilekit plugins list``) or an :class:`~tactilekit.arms.ArmSpec`.
        False: floating.
    object_position : (2,) or (3,) float64, optional
        Where the object frame's centre goes, m. With two values (x, y) the height is
        chosen so the object rests on the table. Default: the arm's ``object_xy``
        (0.5, 0) for the UR5e and floating.
    object_pose : (4, 4) float64, optional
        Full object pose; overrides ``object_position``.
    table : bool
        Add the table (top at z = 0).
    table_size, table_centre : (2,) float, optional
        The table top's extent and centre (x, y), m; default: the arm's.
    mesh_collision : {"auto", "hull", "vhacd", "concave"}
        Collision shape for objects that are not a sphere, box or cylinder: "auto" takes
        the convex hull for convex meshes and a V-HACD decomposition (cached on disk)
        otherwise; "concave" is exact but about 1000x slower per query.
    cache_dir : str, optional
        Where V-HACD decompositions are kept (default ``~/.cache/tactilekit/vhacd``).
    pedestal : float
        Height of a thin post (radius 8 mm) the object stands on, m; 0 puts it on the
        table. A post leaves room around a low object for the hand and the wrist, which
        a table-top object does not (the RH56 palm centre is 12 cm from the flange).

    Attributes
    ----------
    client : int
    shape : the placed shape (world frame)
    object_id, table_id, hand_id : int
        pybullet body ids (``table_id`` is -1 without a table).
    arm : ArmBody or None
    arm_spec : ArmSpec or None
    hand_links : dict str -> int
        Gripper link name to pybullet link index (the root link is -1).
    hand_joints : tuple of str
        The gripper joints its finger groups drive, in group order.
    version : int
        Incremented whenever anything moves (caches key on it).
    """

    def __init__(
        self,
        shape: Any,
        gripper: Gripper,
        arm: bool | str | _arms.ArmSpec = True,
        object_position: tuple[float, ...] | np.ndarray | None = None,
        object_pose: np.ndarray | None = None,
        table: bool = True,
        table_size: tuple[float, float] | None = None,
        table_centre: tuple[float, float] | None = None,
        mesh_collision: str = "auto",
        cache_dir: str | None = None,
        pedestal: float = 0.0,
    ):
        if mesh_collision not in ("auto", "hull", "vhacd", "concave"):
            raise InputError(
                f"mesh_collision must be auto, hull, vhacd or concave, got {mesh_collision!r}"
            )
        if pedestal < 0:
            raise InputError(f"pedestal height must be >= 0, got {pedestal}")
        # the arm's spec first: an unknown name fails before pybullet starts
        spec = None if arm is False or arm is None else _arms.resolve_arm(arm)
        self.arm_spec = spec
        place_from = spec if spec is not None else _arms.UR5e
        if object_position is None:
            object_position = place_from.object_xy
        table_size = place_from.table_size if table_size is None else table_size
        table_centre = place_from.table_centre if table_centre is None else table_centre
        self.gripper = gripper
        self._flange = np.eye(4)
        self.pedestal = float(pedestal)
        self.client = c = p.connect(p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="tactilekit-world-")
        self.version = 0
        self._closed = False
        try:
            self.shape = place(shape, object_position, object_pose, self.pedestal)
            self.table_id = self._add_table(table_size, table_centre) if table else -1
            self.object_id, self.object_collision = object_body(
                c, self.shape, mesh_collision, cache_dir, self._tmp.name
            )
            # Bullet pads convex meshes with a 1 mm collision margin, which would make the
            # gripper "touch" a mesh object 1 mm early; contact needs exact distances
            p.changeDynamics(self.object_id, -1, collisionMargin=0.0, physicsClientId=c)
            self._load_hand()
            self.arm = None
            if spec is not None:
                from .arm import ArmBody

                self.arm = ArmBody(c, spec)
                self._flange = spec.flange_pose()
                # the gripper's mount is a constant of its model (the Gripper interface:
                # "the gripper root link in the arm's tool0 frame"); set_arm ran it on
                # every call, a quarter of its time for the Inspire hand's (issue 14)
                self._mount = np.array(gripper.mount(), np.float64)
                self.set_arm(spec.home_q())
            else:
                self.set_hand_base(np.eye(4))
        except Exception:
            self.close()
            raise

    # -- construction ------------------------------------------------------------------
    def _add_table(self, table_size: tuple[float, float], table_centre: tuple[float, float]) -> int:
        """The table body (with the post under the placed object if any); its body id."""
        c = self.client
        half = [table_size[0] / 2, table_size[1] / 2, TABLE_THICKNESS / 2]
        types, kw = [p.GEOM_BOX], {"halfExtents": [half], "radii": [0.0], "lengths": [0.0]}
        frames = [[table_centre[0], table_centre[1], -TABLE_THICKNESS / 2]]
        if self.pedestal > 0:
            # The post is part of the table body: touching it is touching the table.
            centre = self.shape.pose[:3, 3]
            types.append(p.GEOM_CYLINDER)
            kw["halfExtents"].append([0.0, 0.0, 0.0])
            kw["radii"].append(POST_RADIUS)
            kw["lengths"].append(self.pedestal)
            frames.append([centre[0], centre[1], self.pedestal / 2])
        cs = p.createCollisionShapeArray(
            types, collisionFramePositions=frames, physicsClientId=c, **kw
        )
        return p.createMultiBody(0, cs, physicsClientId=c)

    def _load_hand(self) -> None:
        c = self.client
        self.hand_id = load_gripper(self.gripper, c, self._tmp.name)
        n = p.getNumJoints(self.hand_id, physicsClientId=c)
        root = p.getBodyInfo(self.hand_id, physicsClientId=c)[0].decode()
        self.hand_links: dict[str, int] = {root: -1}
        self._hand_joint_index: dict[str, int] = {}
        self._hand_parent: dict[int, int] = {}
        for j in range(n):
            info = p.getJointInfo(self.hand_id, j, physicsClientId=c)
            self._hand_joint_index[info[1].decode()] = j
            self.hand_links[info[12].decode()] = j
            self._hand_parent[j] = info[16]
        # pybullet places a body by its base's centre-of-mass frame, not its URDF frame
        pos, orn = p.getDynamicsInfo(self.hand_id, -1, physicsClientId=c)[3:5]
        self._hand_inertial = pose_from_quat(np.array(pos), np.array(orn))
        groups = self.gripper.finger_groups()
        names: list[str] = []
        for g in groups:
            for jn in g.joints:
                if jn not in self._hand_joint_index:
                    raise InputError(
                        f"finger group {g.name!r} drives joint {jn!r}, which "
                        f"gripper {self.gripper.name!r}'s URDF does not have"
                    )
                if jn not in names:
                    names.append(jn)
        self.hand_joints = tuple(names)
        self._hand_q = np.zeros(len(names))
        self._hand_joint_ids = [self._hand_joint_index[jn] for jn in names]
        self.hand_base = np.eye(4)

    # -- hand ----------------------------------------------------------------------------
    def link_descendants(self, joint_names: tuple[str, ...] | list[str]) -> set[int]:
        """pybullet link indices moved by any of the gripper joints ``joint_names``."""
        moved = {self._hand_joint_index[j] for j in joint_names}
        out = set()
        for link, _ in sorted(self._hand_parent.items()):
            k = link
            while k != -1:
                if k in moved:
                    out.add(link)
                    break
                k = self._hand_parent[k]
        return out

    def set_hand_base(self, T: np.ndarray) -> None:
        """Put the gripper root link at ``T : (4, 4)`` (world). Arm mode: use set_arm."""
        self._place_hand(np.array(T, np.float64))

    def _place_hand(self, T: np.ndarray) -> None:
        """:meth:`set_hand_base` of a (4, 4) float64 ``T`` this world may keep."""
        com = (T @ self._hand_inertial).tolist()
        # pybullet gets the floats matrix_to_quat gave it (rows_to_quat: the same
        # operations), without scipy's per-call cost
        p.resetBasePositionAndOrientation(
            self.hand_id,
            [com[0][3], com[1][3], com[2][3]],
            rows_to_quat(com),
            physicsClientId=self.client,
        )
        self.hand_base = T
        self.version += 1

    def set_hand_joints(self, q: np.ndarray | Mapping[str, float]) -> None:
        """Set the driven gripper joints: an array over :attr:`hand_joints` or a mapping."""
        if isinstance(q, Mapping):
            new = self._hand_q.copy()
            for name, v in q.items():
                new[self.hand_joints.index(name)] = v
        else:
            new = np.asarray(q, np.float64).reshape(len(self.hand_joints))
        self._hand_q = new
        if len(new):
            p.resetJointStatesMultiDof(
                self.hand_id,
                self._hand_joint_ids,
                [[float(v)] for v in new],
                physicsClientId=self.client,
            )
        self.version += 1

    @property
    def hand_q(self) -> np.ndarray:
        """(h,) float64: the driven gripper joints, in :attr:`hand_joints` order, rad."""
        return self._hand_q.copy()

    def hand_link_poses(self, links: np.ndarray | list[int]) -> np.ndarray:
        """World poses (m, 4, 4) float64 of gripper links (pybullet indices, -1 = root)."""
        links = [int(v) for v in links]
        out = np.empty((len(links), 4, 4))
        real = [i for i, v in enumerate(links) if v >= 0]
        if real:
            states = p.getLinkStates(
                self.hand_id,
                [links[i] for i in real],
                computeForwardKinematics=1,
                physicsClientId=self.client,
            )
            pos = np.array([s[4] for s in states])
            orn = np.array([s[5] for s in states])
            out[real] = pose_from_quat(pos, orn)
        for i, v in enumerate(links):
            if v < 0:
                out[i] = self.hand_base
        return out

    # -- arm -----------------------------------------------------------------------------
    def set_arm(self, q: np.ndarray) -> None:
        """Set the arm joints ``q : (j,)`` rad and carry the gripper along (arm mode)."""
        if self.arm is None:
            raise InputError("this world has a floating gripper, no arm")
        self.arm.set_q(q)
        # the mount cached: the planner's exact check runs this once per state (issue 14)
        self._place_hand(self.arm.tool0_pose() @ self._flange @ self._mount)

    @property
    def arm_flange(self) -> np.ndarray:
        """(4, 4) float64: the gripper mount frame in the arm's tool flange (the arm spec's
        ``flange``; identity for the UR5e and floating)."""
        return self._flange.copy()

    @property
    def arm_q(self) -> np.ndarray | None:
        """(j,) float64 arm joints, rad, or None in floating mode."""
        return None if self.arm is None else self.arm.q.copy()

    # -- moved to collision.py and SimArm (kept one version, deprecated) -----------------
    def hand_distances(self, body: int, max_distance: float) -> dict[int, float]:
        """Deprecated: :func:`tactilekit.sim.collision.hand_distances`."""
        from . import collision

        _moved("World.hand_distances", "tactilekit.sim.collision.hand_distances(world, ...)")
        return collision.hand_distances(self, body, max_distance)

    def collisions(self, margin: float = 0.0, hand_object: bool = True) -> list[str]:
        """Deprecated: :func:`tactilekit.sim.collision.collisions`."""
        from . import collision

        _moved("World.collisions", "tactilekit.sim.collision.collisions(world, ...)")
        return collision.collisions(self, margin, hand_object)

    def is_valid(self, q: np.ndarray, margin: float = 0.0, hand_object: bool = True) -> np.ndarray:
        """Deprecated: :func:`tactilekit.sim.collision.is_valid` (or ``robot.arm.is_valid``)."""
        from . import collision

        _moved("World.is_valid", "robot.arm.is_valid(q) or tactilekit.sim.collision.is_valid")
        return collision.is_valid(self, q, margin, hand_object)

    @property
    def kin(self) -> Any:
        """Deprecated: ``robot.arm.kinematics`` (an ArmKinematics for this gripper)."""
        from ..kinematics import ArmKinematics

        _moved("World.kin", "robot.arm.kinematics or ArmKinematics.for_gripper(gripper)")
        return None if self.arm is None else ArmKinematics.for_gripper(self.gripper, self.arm_spec)

    # -- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the pybullet client and remove the temporary files."""
        if self._closed:
            return
        self._closed = True
        try:
            p.disconnect(self.client)
        except p.error:
            pass
        self._tmp.cleanup()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
