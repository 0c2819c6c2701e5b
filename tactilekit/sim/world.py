"""A pybullet DIRECT world: table, object, tactile hand, optionally on a UR5e.

Layout (see ``docs/simulator.md``): the world frame is the robot base frame, z up. A
table whose top surface is the plane z = 0 spans the robot's workspace; the object rests
on it in front of the robot (its frame centred at ``object_position``, default
x = 0.5 m, y = 0, lifted so its lowest point touches z = 0). The gripper is loaded from
its URDF text as its own fixed-base body and *placed*: in arm mode its root link is put at
``FK(tool0) @ gripper.mount()`` every time the arm moves (two bodies rather than one merged
URDF, so any gripper plugin works unchanged and floating and arm modes share all code);
in floating mode its root link is put directly where asked.

Nothing is ever simulated dynamically: poses are set kinematically and pybullet answers
distance queries. Every call names this world's own client id, so several worlds can
coexist in one process. The GUI is never used.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ExecutionError, InputError
from ..interfaces import Gripper
from ._math import matrix_to_quat, pose_matrix
from ._pb import p, quiet_stdout

log = logging.getLogger(__name__)

#: Default object position on the table (x, y), m: in front of the robot, well in reach.
DEFAULT_OBJECT_XY = (0.5, 0.0)
#: Default table top extent (x, y), m, and its centre: covers the arm's reach in front.
DEFAULT_TABLE_SIZE = (1.6, 1.2)
DEFAULT_TABLE_CENTRE = (0.4, 0.0)
TABLE_THICKNESS = 0.05
#: Radius of the post an object can stand on (``pedestal``), m.
POST_RADIUS = 0.008


def _bounds(shape: Any) -> np.ndarray:
    b = shape.bounds() if callable(shape.bounds) else shape.bounds
    b = np.asarray(b, np.float64)
    if b.shape != (2, 3):
        raise InputError(f"shape bounds must be (2, 3) [min; max], got {b.shape}")
    return b


def _pose(shape: Any) -> np.ndarray:
    T = getattr(shape, "pose", None)
    T = T() if callable(T) else T
    return np.eye(4) if T is None else np.asarray(T, np.float64)


def _geometry_pose(shape: Any) -> np.ndarray:
    """Pose of the shape's principal axes in the world (``geometry_pose`` when the shape
    has an internal tilt, else ``pose``): primitives are aligned with these axes."""
    T = getattr(shape, "geometry_pose", None)
    T = T() if callable(T) else T
    return _pose(shape) if T is None else np.asarray(T, np.float64)


def _first_attr(obj: Any, names: tuple[str, ...]) -> Any:
    for n in names:
        v = getattr(obj, n, None)
        if v is not None and not callable(v):
            return v
    return None


def primitive_of(shape: Any) -> tuple[str, dict[str, Any]] | None:
    """The exact pybullet primitive for a shape, if it is a sphere, box or cylinder.

    Recognised by class name and parameters (``radius``; ``half_extents`` or full
    ``extents``/``size``; cylinder ``radius`` + ``height``/``length``, axis along the
    shape's z). The answer is verified against the shape's own SDF at points of the
    primitive's surface, so a shape whose conventions differ falls back to a mesh.

    Returns
    -------
    (kind, params) or None
        kind is "sphere" (radius), "box" (halfExtents) or "cylinder" (radius, height).
    """
    name = type(shape).__name__.lower()
    found: tuple[str, dict[str, Any]] | None = None
    r = _first_attr(shape, ("radius",))
    if "sphere" in name and r is not None and np.ndim(r) == 0:
        found = ("sphere", {"radius": float(r)})
    elif name in ("box", "cuboid") or name.endswith("box"):
        half = _first_attr(shape, ("half_extents", "half_size"))
        if half is None:
            full = _first_attr(shape, ("extents", "size", "dims", "dimensions"))
            half = None if full is None else np.asarray(full, float) / 2
        if half is not None and np.shape(half) == (3,):
            found = ("box", {"halfExtents": [float(v) for v in half]})
    elif "cylinder" in name and "ellip" not in name and r is not None and np.ndim(r) == 0:
        h = _first_attr(shape, ("height", "length"))
        if h is not None and np.ndim(h) == 0:
            found = ("cylinder", {"radius": float(r), "height": float(h)})
    if found is None:
        return None
    kind, prm = found
    if kind == "sphere":
        rr = prm["radius"]
        local = np.vstack([np.eye(3) * rr, -np.eye(3) * rr])
    elif kind == "box":
        hh = np.asarray(prm["halfExtents"])
        local = np.vstack([np.diag(hh), -np.diag(hh)])
    else:
        rr, hh = prm["radius"], prm["height"] / 2
        local = np.array(
            [
                [rr, 0, 0],
                [0, rr, 0],
                [-rr, 0, 0],
                [0, 0, hh],
                [0, 0, -hh],
                [rr * 0.5, 0, hh],
                [0, -rr * 0.5, -hh],
            ]
        )
    T = _geometry_pose(shape)
    world = local @ T[:3, :3].T + T[:3, 3]
    try:
        ok = np.abs(np.asarray(shape.sdf(world), float)).max() < 1e-6
    except Exception:  # a shape that cannot answer is not recognised
        ok = False
    return found if ok else None


def _mesh_arrays(shape: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) and faces (f, 3) of the shape's mesh, in the world frame."""
    mesh = shape.to_mesh()
    if isinstance(mesh, tuple):
        V, F = mesh
    else:
        V, F = mesh.vertices, mesh.faces
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    # to_mesh() may answer in the world frame (posed) or the shape's own frame: the
    # SDF vanishes on the surface in the world frame, so ask it
    idx = np.linspace(0, len(V) - 1, min(len(V), 64)).astype(int)
    if np.median(np.abs(np.asarray(shape.sdf(V[idx]), float))) > 1e-4:
        T = _pose(shape)
        V = V @ T[:3, :3].T + T[:3, 3]
    return V, F


def _is_convex(V: np.ndarray, F: np.ndarray) -> bool:
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    try:
        hull = m.convex_hull.volume
        return bool(m.is_volume and abs(m.volume - hull) <= 1e-3 * hull)
    except Exception:
        return False


class World:
    """Table, object and gripper (floating or on a UR5e) in a pybullet DIRECT client.

    Parameters
    ----------
    shape : geometry shape
        The object, in its own frame (``sdf``, ``normals_at``, ``to_mesh``, ``bounds``,
        ``with_pose``). It is placed with ``shape.with_pose(...)``; the placed shape is
        :attr:`shape`.
    gripper : Gripper
    arm : bool
        True: the gripper is mounted on a UR5e at the world origin. False: floating.
    object_position : (2,) or (3,) float64
        Where the object frame's centre goes, m. With two values (x, y) the height is
        chosen so the object rests on the table.
    object_pose : (4, 4) float64, optional
        Full object pose; overrides ``object_position``.
    table : bool
        Add the table (top at z = 0).
    mesh_collision : {"auto", "hull", "vhacd", "concave"}
        Collision shape for objects that are not a sphere, box or cylinder: "auto" takes
        the convex hull for convex meshes and a V-HACD decomposition (cached on disk)
        otherwise; "concave" is exact but about 1000x slower per query (see stack.md).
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
    kin : tactilekit.kinematics.ArmKinematics or None
        Batched FK/IK for this gripper's palm (arm mode).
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
        arm: bool = True,
        object_position: tuple[float, ...] | np.ndarray = DEFAULT_OBJECT_XY,
        object_pose: np.ndarray | None = None,
        table: bool = True,
        table_size: tuple[float, float] = DEFAULT_TABLE_SIZE,
        table_centre: tuple[float, float] = DEFAULT_TABLE_CENTRE,
        mesh_collision: str = "auto",
        cache_dir: str | None = None,
        pedestal: float = 0.0,
    ):
        if mesh_collision not in ("auto", "hull", "vhacd", "concave"):
            raise InputError(
                f"mesh_collision must be auto, hull, vhacd or concave, got {mesh_collision!r}"
            )
        self.gripper = gripper
        self.client = p.connect(p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="tactilekit-world-")
        self.version = 0
        self._closed = False
        try:
            self._build(
                shape,
                arm,
                object_position,
                object_pose,
                table,
                table_size,
                table_centre,
                mesh_collision,
                cache_dir,
                pedestal,
            )
        except Exception:
            self.close()
            raise

    # -- construction ------------------------------------------------------------------
    def _build(
        self,
        shape,
        arm,
        object_position,
        object_pose,
        table,
        table_size,
        table_centre,
        mesh_collision,
        cache_dir,
        pedestal,
    ) -> None:
        c = self.client
        self.table_id = -1
        if pedestal < 0:
            raise InputError(f"pedestal height must be >= 0, got {pedestal}")
        self.pedestal = float(pedestal)
        self.shape = self._place(shape, object_position, object_pose, self.pedestal)
        if table:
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
            self.table_id = p.createMultiBody(0, cs, physicsClientId=c)
        self.object_collision = "none"
        self.object_id = self._object_body(mesh_collision, cache_dir)
        # Bullet pads convex meshes with a 1 mm collision margin, which would make the
        # gripper "touch" a mesh object 1 mm early; contact needs exact distances
        p.changeDynamics(self.object_id, -1, collisionMargin=0.0, physicsClientId=c)
        self._load_hand()
        for link in self.hand_links.values():
            p.changeDynamics(self.hand_id, link, collisionMargin=0.0, physicsClientId=c)
        self.arm = None
        self.kin = None
        if arm:
            from ..kinematics import UR5E_HOME, ArmKinematics
            from .arm import ArmBody

            self.arm = ArmBody(c)
            self.kin = ArmKinematics.for_gripper(self.gripper)
            self.set_arm(UR5E_HOME)
        else:
            self.set_hand_base(np.eye(4))

    @staticmethod
    def _place(shape, object_position, object_pose, pedestal=0.0):
        if object_pose is not None:
            return shape.with_pose(np.asarray(object_pose, np.float64))
        pos = np.asarray(object_position, np.float64).reshape(-1)
        if pos.shape not in ((2,), (3,)):
            raise InputError(f"object_position must be (x, y) or (x, y, z), got {pos.shape}")
        T = np.eye(4)
        T[:2, 3] = pos[:2]
        if len(pos) == 3:
            T[2, 3] = pos[2]
            return shape.with_pose(T)
        b = _bounds(shape)
        T[2, 3] = pedestal + (b[1, 2] - b[0, 2]) / 2  # half its height, for a centred frame
        placed = shape.with_pose(T)
        low = _bounds(placed)[0, 2] - pedestal
        if abs(low) > 1e-9:  # frame not centred: lift so the lowest point is on the support
            T[2, 3] -= low
            placed = shape.with_pose(T)
        return placed

    def _object_body(self, mesh_collision: str, cache_dir: str | None) -> int:
        c = self.client
        prim = primitive_of(self.shape)
        T = _geometry_pose(self.shape)
        if prim is not None:
            kind, prm = prim
            geom = {"sphere": p.GEOM_SPHERE, "box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER}
            cs = p.createCollisionShape(geom[kind], physicsClientId=c, **prm)
            self.object_collision = kind
            return p.createMultiBody(
                0,
                cs,
                basePosition=T[:3, 3].tolist(),
                baseOrientation=matrix_to_quat(T[:3, :3]).tolist(),
                physicsClientId=c,
            )
        V, F = _mesh_arrays(self.shape)
        mode = mesh_collision
        if mode == "auto":
            mode = "hull" if _is_convex(V, F) else "vhacd"
        if mode == "hull":
            cs = p.createCollisionShape(p.GEOM_MESH, vertices=V.tolist(), physicsClientId=c)
        elif mode == "concave":
            cs = p.createCollisionShape(
                p.GEOM_MESH,
                vertices=V.tolist(),
                indices=F.reshape(-1).tolist(),
                flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
                physicsClientId=c,
            )
        else:
            path = self._vhacd(V, F, cache_dir)
            cs = p.createCollisionShape(p.GEOM_MESH, fileName=path, physicsClientId=c)
        self.object_collision = mode
        return p.createMultiBody(0, cs, physicsClientId=c)

    def _vhacd(self, V: np.ndarray, F: np.ndarray, cache_dir: str | None) -> str:
        """Convex decomposition of a world-frame mesh, cached by its content."""
        import trimesh

        root = Path(cache_dir or os.path.join(Path.home(), ".cache", "tactilekit", "vhacd"))
        root.mkdir(parents=True, exist_ok=True)
        key = hashlib.sha1(np.round(V, 7).tobytes() + F.tobytes()).hexdigest()[:16]
        out = root / f"{key}.obj"
        if not out.exists():
            src = Path(self._tmp.name) / f"{key}-in.obj"
            trimesh.Trimesh(V, F, process=False).export(src)
            tmp_out = root / f"{key}.{os.getpid()}.tmp.obj"
            log.info("V-HACD decomposition of a %d-face mesh (cached in %s)", len(F), root)
            with quiet_stdout():
                p.vhacd(
                    str(src),
                    str(tmp_out),
                    str(Path(self._tmp.name) / "vhacd.log"),
                    physicsClientId=self.client,
                )
            os.replace(tmp_out, out)  # atomic, so a concurrent world never reads half a file
        return str(out)

    def _load_hand(self) -> None:
        c = self.client
        path = Path(self._tmp.name) / f"{self.gripper.name or 'gripper'}.urdf"
        path.write_text(self.gripper.urdf())
        try:
            with quiet_stdout():
                self.hand_id = p.loadURDF(str(path), useFixedBase=True, physicsClientId=c)
        except p.error as exc:
            raise ExecutionError(
                f"pybullet cannot load gripper {self.gripper.name!r}'s URDF: {exc}"
            ) from None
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
        self._hand_inertial = pose_matrix(np.array(pos), np.array(orn))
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
        T = np.asarray(T, np.float64)
        com = T @ self._hand_inertial
        p.resetBasePositionAndOrientation(
            self.hand_id,
            com[:3, 3].tolist(),
            matrix_to_quat(com[:3, :3]).tolist(),
            physicsClientId=self.client,
        )
        self.hand_base = T.copy()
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
            out[real] = pose_matrix(pos, orn)
        for i, v in enumerate(links):
            if v < 0:
                out[i] = self.hand_base
        return out

    # -- arm -----------------------------------------------------------------------------
    def set_arm(self, q: np.ndarray) -> None:
        """Set the arm joints ``q : (6,)`` rad and carry the gripper along (arm mode)."""
        if self.arm is None:
            raise InputError("this world has a floating gripper, no arm")
        self.arm.set_q(q)
        self.set_hand_base(self.arm.tool0_pose() @ self.gripper.mount())

    @property
    def arm_q(self) -> np.ndarray | None:
        """(6,) float64 arm joints, rad, or None in floating mode."""
        return None if self.arm is None else self.arm.q.copy()

    # -- distances -----------------------------------------------------------------------
    def hand_distances(self, body: int, max_distance: float) -> dict[int, float]:
        """Smallest signed distance of each gripper link to ``body`` within a range.

        Parameters
        ----------
        body : int
            pybullet body (e.g. :attr:`object_id`, :attr:`table_id`).
        max_distance : float
            Links farther than this are left out, m.

        Returns
        -------
        dict link index -> distance (m, negative when penetrating)
        """
        out: dict[int, float] = {}
        if body < 0:
            return out
        for pt in p.getClosestPoints(self.hand_id, body, max_distance, physicsClientId=self.client):
            link, d = pt[3], pt[8]
            if d < out.get(link, np.inf):
                out[link] = d
        return out

    def collisions(self, margin: float = 0.0, hand_object: bool = True) -> list[str]:
        """What collides in the current configuration (an empty list when nothing).

        Checks the arm (if any) against the table (its base excepted), the object and
        itself (non-adjacent links), the gripper against the table, the arm (but not the
        wrist it is mounted on) and, with ``hand_object``, the object.

        Parameters
        ----------
        margin : float
            Anything closer than this counts as a collision, m.
        """
        c = self.client
        hits: list[str] = []

        def close(a, b, **kw):
            return [
                pt
                for pt in p.getClosestPoints(a, b, margin, physicsClientId=c, **kw)
                if pt[8] < margin
            ]

        if self.table_id >= 0 and close(self.hand_id, self.table_id):
            hits.append("hand-table")
        if hand_object and close(self.hand_id, self.object_id):
            hits.append("hand-object")
        if self.arm is not None:
            from .arm import MOUNT_LINK, TABLE_EXEMPT_LINKS, self_collision_pairs

            a = self.arm.id
            if self.table_id >= 0 and any(
                pt[3] not in TABLE_EXEMPT_LINKS for pt in close(a, self.table_id)
            ):
                hits.append("arm-table")
            if close(a, self.object_id):
                hits.append("arm-object")
            if any(pt[4] != MOUNT_LINK for pt in close(self.hand_id, a)):
                hits.append("hand-arm")
            for la, lb in self_collision_pairs():
                if close(a, a, linkIndexA=la, linkIndexB=lb):
                    hits.append(f"arm-self-{la}-{lb}")
                    break
        return hits

    def is_valid(self, q: np.ndarray, margin: float = 0.0, hand_object: bool = True) -> np.ndarray:
        """Batched validity for a planner: within joint limits and collision-free.

        The gripper keeps its current finger positions; the arm is put back where it
        was afterwards.

        Parameters
        ----------
        q : (k, 6) float64
            Arm configurations, rad.
        margin : float
            Clearance below which a pair counts as colliding, m.
        hand_object : bool
            Count gripper-object contact as a collision (True for free-space motion).

        Returns
        -------
        valid : (k,) bool
        """
        if self.arm is None:
            raise InputError("is_valid needs an arm; this world's gripper is floating")
        Q = np.asarray(q, np.float64)
        if Q.ndim == 1:
            Q = Q[None]
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise InputError(f"configurations must have shape (k, 6), got {np.shape(q)}")
        inside = np.all((Q >= self.arm.lower - 1e-9) & (Q <= self.arm.upper + 1e-9), axis=1)
        out = np.zeros(len(Q), bool)
        q0 = self.arm.q.copy()
        try:
            for i in np.flatnonzero(inside):
                self.set_arm(Q[i])
                out[i] = not self.collisions(margin, hand_object)
        finally:
            self.set_arm(q0)
        return out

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
