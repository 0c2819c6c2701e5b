"""The robot as a recording draws it: a mesh per URDF link and the links' world poses.

:class:`RobotModel` reads the arm's and the gripper's URDFs (yourdfpy parses them), turns
every link's visual geometry into one triangle mesh in that link's frame (mesh files
through trimesh, boxes, cylinders and spheres built by trimesh) and computes every
link's pose in the world from a joint vector (forward kinematics over the URDF tree,
batched over steps). The recorder writes the meshes once (a ``foxglove.SceneUpdate``)
and the link poses at every recorded joint state (``foxglove.FrameTransforms``); the
episode page draws the same meshes at the same poses.

Frame names are ``arm/<link>`` and ``hand/<link>``: the arm's and the gripper's URDFs
are separate files whose link names could clash. The arm's root link is the world
frame; the gripper's root link sits at ``tool0 @ gripper.mount()`` (the simulator's
rule, :mod:`tactilekit.sim.world`), or where the caller says for a floating hand.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

#: Colour of a link whose visuals name none (RGBA, 0..1).
DEFAULT_COLOUR = (0.7, 0.7, 0.72, 1.0)


@dataclass
class LinkMesh:
    """One link's visual geometry in its own frame.

    Attributes
    ----------
    frame : str
        ``arm/<link>`` or ``hand/<link>``.
    vertices : (v, 3) float64
        m, in the link frame.
    faces : (f, 3) int64
    colour : (4,) float
        RGBA, 0..1 (the first visual's material).
    """

    frame: str
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple[float, float, float, float] = DEFAULT_COLOUR


@dataclass
class _Joint:
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    kind: str
    axis: np.ndarray  # (3,)
    name: str
    mimic: tuple[str, float, float] | None = None


@dataclass
class _Chain:
    """One URDF's tree: its root link and joints in an order parents come first."""

    prefix: str
    root: str
    joints: list[_Joint] = field(default_factory=list)
    links: list[str] = field(default_factory=list)


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations by ``angles : (k,)`` rad about the unit ``axis : (3,)``."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _chain(urdf: Any, prefix: str) -> _Chain:
    robot = urdf.robot
    children = {j.child for j in robot.joints}
    roots = [link.name for link in robot.links if link.name not in children]
    if len(roots) != 1:
        raise InputError(f"URDF {robot.name!r} must have one root link, has {roots}")
    chain = _Chain(prefix, roots[0], links=[roots[0]])
    by_parent: dict[str, list[Any]] = {}
    for j in robot.joints:
        by_parent.setdefault(j.parent, []).append(j)
    todo = [roots[0]]
    while todo:
        parent = todo.pop(0)
        for j in by_parent.get(parent, []):
            axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), np.float64)
            norm = np.linalg.norm(axis)
            mimic = None
            if j.mimic is not None:
                mimic = (
                    j.mimic.joint,
                    float(j.mimic.multiplier or 1.0),
                    float(j.mimic.offset or 0.0),
                )
            chain.joints.append(
                _Joint(
                    j.parent,
                    j.child,
                    np.eye(4) if j.origin is None else np.asarray(j.origin, np.float64),
                    j.type,
                    axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]),
                    j.name,
                    mimic,
                )
            )
            chain.links.append(j.child)
            todo.append(j.child)
    return chain


def _visual_mesh(visual: Any, base: Path | None) -> Any:
    """A visual's geometry as a trimesh in its link frame, or None (nothing drawable)."""
    import trimesh

    g = visual.geometry
    if g.box is not None:
        mesh = trimesh.creation.box(extents=np.asarray(g.box.size, float))
    elif g.cylinder is not None:
        mesh = trimesh.creation.cylinder(
            radius=float(g.cylinder.radius), height=float(g.cylinder.length), sections=24
        )
    elif g.sphere is not None:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=float(g.sphere.radius))
    elif g.mesh is not None:
        name = g.mesh.filename
        for scheme in ("file://", "package://"):
            if name.startswith(scheme):
                name = name[len(scheme) :]
        path = Path(name)
        if not path.is_absolute() and base is not None:
            path = base / path
        if not path.is_file():
            return None  # a mesh the URDF names but does not ship: the link is not drawn
        mesh = _mesh_file(path)
        if g.mesh.scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(g.mesh.scale, float), 3))
    else:
        return None
    if visual.origin is not None:
        mesh.apply_transform(np.asarray(visual.origin, np.float64))
    return mesh


def _mesh_file(path: Path) -> Any:
    """The triangle mesh of a visual's file, as trimesh loads it (unprocessed).

    Parsing a UR5e's seven OBJ files takes 1-2.5 s, paid by every recording with the
    robot in it; their vertices and faces are cached, keyed by the file's bytes.
    """
    import trimesh

    from .. import cache

    def load() -> dict[str, np.ndarray]:
        mesh = trimesh.load(path, force="mesh", process=False)
        return {
            "vertices": np.asarray(mesh.vertices, np.float64),
            "faces": np.asarray(mesh.faces, np.int64),
        }

    key = cache.content_key("visual-mesh", 1, cache.file_digest(path), path.suffix.lower())
    arrays, _ = cache.cached_arrays("visual", key, load)
    return trimesh.Trimesh(arrays["vertices"], arrays["faces"], process=False)


def _colour(visual: Any, materials: dict[str, Any]) -> tuple[float, float, float, float] | None:
    mat = visual.material
    if mat is None:
        return None
    if mat.color is None and mat.name in materials:
        mat = materials[mat.name]
    if mat is None or mat.color is None:
        return None
    return tuple(float(v) for v in mat.color.rgba)  # type: ignore[return-value]


def _link_meshes(urdf: Any, prefix: str, base: Path | None) -> list[LinkMesh]:
    import trimesh

    materials = {m.name: m for m in urdf.robot.materials if m.name}
    out = []
    for link in urdf.robot.links:
        parts, colour = [], None
        for visual in link.visuals:
            mesh = _visual_mesh(visual, base)
            if mesh is None or not len(mesh.faces):
                continue
            parts.append(mesh)
            colour = colour or _colour(visual, materials)
        if not parts:
            continue
        mesh = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        # OBJ files split vertices at every texture and normal seam: merged, a UR5e's
        # visual meshes take a third of the bytes (2.4 MB of GLB instead of 5.9 MB)
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        out.append(
            LinkMesh(
                f"{prefix}/{link.name}",
                np.asarray(mesh.vertices, np.float64),
                np.asarray(mesh.faces, np.int64),
                colour or DEFAULT_COLOUR,
            )
        )
    return out


def _urdf_bytes(path: Path) -> bytes:
    """The URDF's text without the ``drake:`` attributes yourdfpy's parser trips on."""
    from ..kinematics import ur5e_urdf_bytes, ur5e_urdf_path

    if path == Path(ur5e_urdf_path()):
        return ur5e_urdf_bytes()
    if not path.is_file():
        raise InputError(f"arm URDF not found: {path}")
    return path.read_bytes()


class RobotModel:
    """The arm (optional) and the gripper: link meshes and forward kinematics.

    Parameters
    ----------
    gripper_urdf : str
        The gripper's URDF text (:meth:`tactilekit.interfaces.Gripper.urdf`).
    mount : (4, 4) float64
        The gripper's root link in the arm's ``tool0`` frame.
    arm_urdf : str or Path, optional
        Path of the arm's URDF (its mesh files beside it); None for a floating hand.
    tool_link : str
        The arm link the gripper is mounted on.
    palm : (4, 4) float64, optional
        The palm frame in the gripper's root link (places a floating hand by its palm).
    """

    def __init__(
        self,
        gripper_urdf: str,
        mount: np.ndarray | None = None,
        arm_urdf: str | Path | None = None,
        tool_link: str = "tool0",
        palm: np.ndarray | None = None,
    ) -> None:
        import yourdfpy

        self.mount = np.eye(4) if mount is None else np.asarray(mount, np.float64)
        self.palm = np.eye(4) if palm is None else np.asarray(palm, np.float64)
        hand = yourdfpy.URDF.load(
            io.StringIO(gripper_urdf), load_meshes=False, build_scene_graph=False
        )
        self._hand = _chain(hand, "hand")
        self.meshes: list[LinkMesh] = _link_meshes(hand, "hand", None)
        self._arm: _Chain | None = None
        self.tool_link = tool_link
        if arm_urdf is not None:
            arm = yourdfpy.URDF.load(
                io.BytesIO(_urdf_bytes(Path(arm_urdf))), load_meshes=False, build_scene_graph=False
            )
            self._arm = _chain(arm, "arm")
            if tool_link not in self._arm.links:
                raise InputError(f"arm URDF has no link {tool_link!r} to mount the gripper on")
            self.meshes = _link_meshes(arm, "arm", Path(arm_urdf).parent) + self.meshes

    @classmethod
    def of_robot(cls, robot: Any) -> RobotModel:
        """The model of a :class:`~tactilekit.interfaces.Robot`: its gripper, and the UR5e
        when it has an arm (an arm that names its own URDF in ``urdf_path`` gets that)."""
        gripper = robot.gripper
        arm_urdf = None
        mount, tool_link = np.asarray(gripper.mount(), np.float64), "tool0"
        arm = getattr(robot, "arm", None)
        if arm is not None:
            arm_urdf = getattr(arm, "urdf_path", None)
            if arm_urdf is None:
                from ..kinematics import ur5e_urdf_path

                arm_urdf = ur5e_urdf_path()  # an arm that does not say: the UR5e
            spec = getattr(arm, "spec", None)  # the simulator's arm has an ArmSpec
            if spec is not None:
                mount, tool_link = spec.flange_pose() @ mount, spec.tool_link
        return cls(gripper.urdf(), mount, arm_urdf, tool_link, palm=gripper.palm_frame())

    @property
    def has_arm(self) -> bool:
        return self._arm is not None

    @property
    def frames(self) -> list[str]:
        """Every link's frame name: the arm's links, then the gripper's."""
        chains = ([self._arm] if self._arm is not None else []) + [self._hand]
        return [f"{c.prefix}/{link}" for c in chains for link in c.links]

    def link_poses(
        self,
        names: list[str] | tuple[str, ...],
        q: np.ndarray,
        hand_base: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """World poses of every link, for one or many joint vectors.

        Parameters
        ----------
        names : list of str
            The joint names of the columns of ``q`` (arm and gripper joints, any order;
            joints not named stay at 0).
        q : (j,) or (k, j) float64
            Joint positions, rad (m for prismatic joints).
        hand_base : (4, 4) or (k, 4, 4) float64, optional
            The gripper root link in the world: needed without an arm, ignored with one.

        Returns
        -------
        dict frame name -> (k, 4, 4) float64 (k = 1 for a single ``q``)
        """
        Q = np.atleast_2d(np.asarray(q, np.float64))
        if Q.shape[1] != len(names):
            raise InputError(f"{len(names)} joint names for {Q.shape[1]} joint values")
        values = {n: Q[:, i] for i, n in enumerate(names)}
        k = len(Q)
        out: dict[str, np.ndarray] = {}
        if self._arm is not None:
            out.update(self._fk(self._arm, values, np.broadcast_to(np.eye(4), (k, 4, 4))))
            base = out[f"arm/{self.tool_link}"] @ self.mount
        elif hand_base is None:
            raise InputError("a floating hand needs hand_base (its root link's world pose)")
        else:
            base = np.broadcast_to(np.asarray(hand_base, np.float64), (k, 4, 4))
        out.update(self._fk(self._hand, values, base))
        return out

    @staticmethod
    def _fk(chain: _Chain, values: dict[str, np.ndarray], root: np.ndarray) -> dict[str, Any]:
        k = len(root)
        poses = {chain.root: np.array(root)}
        zero = np.zeros(k)
        for j in chain.joints:
            if j.mimic is not None:
                v = j.mimic[1] * values.get(j.mimic[0], zero) + j.mimic[2]
            else:
                v = values.get(j.name, zero)
            T = poses[j.parent] @ j.origin
            if j.kind in ("revolute", "continuous"):
                M = np.broadcast_to(np.eye(4), (k, 4, 4)).copy()
                M[:, :3, :3] = _rotations(j.axis, v)
                T = T @ M
            elif j.kind == "prismatic":
                M = np.broadcast_to(np.eye(4), (k, 4, 4)).copy()
                M[:, :3, 3] = v[:, None] * j.axis
                T = T @ M
            # fixed (and floating/planar, which a URDF of a mounted robot does not move)
            poses[j.child] = np.broadcast_to(T, (k, 4, 4)).copy()
        return {f"{chain.prefix}/{name}": T for name, T in poses.items()}


#: glTF is Y-up (glTF 2.0, section 3.4); tactilekit's frames are Z-up. A link mesh goes
#: into its GLB turned by this rotation (x, y, z) -> (x, z, -y), so a viewer that turns
#: glTF's Y-up into its Z-up world draws it in the link frame: Foxglove's 3D panel turns
#: every glTF scene +90 degrees about x (its ModelCache, "THREE.js uses Y-up").
Z_UP_TO_GLTF = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def link_glb(mesh: LinkMesh) -> bytes:
    """One link's mesh as a binary glTF (GLB), in glTF's Y-up axes (:data:`Z_UP_TO_GLTF`).

    No normals: a glTF viewer shades a mesh without them flat (three.js's loader does),
    and they would double the bytes.
    """
    import trimesh

    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    tm.apply_transform(Z_UP_TO_GLTF)
    return trimesh.exchange.gltf.export_glb(trimesh.Scene(tm), include_normals=False)
