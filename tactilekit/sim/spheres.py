"""A sphere model of an arm and its gripper: batched, conservative validity.

pybullet answers one configuration at a time (about 3000-4000 a second from Python);
a sampling planner asks tens of thousands. :class:`SphereModel` answers a whole batch
in a few vectorised numpy calls: every collision shape of every arm and gripper link is
covered by spheres (fitted once, cached on disk by the geometry's content), the spheres
are carried by a numpy forward kinematics of the pybullet body itself, and each is
checked against the table and its post (their boxes and cylinders, analytically), the
object (its signed distance: the shape's analytic one for primitives, a lower bound read
from the mesh SDF grid for meshes) and, between non-adjacent links, the other spheres.

Conservative by construction: a sphere contains every point of its share of a link
(the radius is the farthest point of a dense net of the shape's surface and interior,
plus the net's spacing), plus :data:`CONVEX_MARGIN` for the margin Bullet pads the arm's
convex meshes with and :data:`SAFETY` for everything rounding can do. So the model calls
a configuration free only when pybullet does too; it may call a configuration that
pybullet finds free colliding (near misses within a few millimetres), which only costs
a planner some free space. ``docs/performance.md`` has the measured rates.

Every arm comes from its :class:`~tactilekit.sim.arm.ArmBody`: its collision links, the
link pairs it checks (:meth:`~tactilekit.sim.arm.ArmBody.self_collision_pairs`), its
mount and table-exempt links and its joints. Pairs whose relative pose depends on two
joints only (links two apart), and the gripper against a link one joint from it, are
tabulated instead (:class:`_Clearance`; for arms other than the UR5e, whose answers stay
as measured, :class:`_SphereClearance`, bounded sphere by sphere and tighter). Mesh
shapes pybullet made itself (its hulls of URDF cylinders: the UR3e's, the UR10e's) are
read back from it. An arm's
:attr:`~tactilekit.arms.ArmSpec.sphere_model` says whether the fit is verified
conservative for it (``tests/sim/test_spheres.py``); the model builds for any arm.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..transforms import pose_from_quat
from ._pb import p, quiet_stdout
from .arm import configurations
from .objects import mesh_arrays

if TYPE_CHECKING:
    from .world import World

log = logging.getLogger(__name__)

#: Spacing of the point net a shape's spheres must contain, m. Every point of the
#: shape's surface is within this of a net point, so it is added to each radius.
NET_STEP = 1.5e-3
#: Bullet pads convex mesh shapes (the arms' links, and the hulls it makes of URDF
#: cylinders) with a 1 mm collision margin and reports distances to the padded shape; the
#: gripper's and the object's are set to 0. Added to every arm link with a shape that is
#: not a sphere.
CONVEX_MARGIN = 1e-3
#: Added to every radius on top: rounding of the fit, of Bullet's GJK and of the SDFs.
SAFETY = 0.5e-3
#: Most spheres a single collision shape gets.
MAX_PER_SHAPE = 12
#: A shape longer than this gets :data:`MAX_PER_SHAPE` spheres, m.
LARGE = 0.06
#: Bump when the fitting changes, so old cache files are not reused.
_FIT_VERSION = 3


@dataclass(frozen=True)
class Spheres:
    """Spheres in one link's frame.

    Attributes
    ----------
    centres : (n, 3) float64
        m, in the link's URDF frame.
    radii : (n,) float64
        m, already inflated by the net spacing (not by the margins).
    """

    centres: np.ndarray
    radii: np.ndarray


# -- fitting ---------------------------------------------------------------------------
def _shape_mesh(geom: int, dims: Any, filename: bytes, vertices: np.ndarray | None = None) -> Any:
    """A convex trimesh containing one pybullet collision shape (its local frame), or the
    hull of ``vertices`` (a mesh pybullet made itself, read back from it)."""
    import trimesh

    if vertices is not None:
        return trimesh.Trimesh(np.asarray(vertices, float), process=False).convex_hull

    if geom == p.GEOM_BOX:
        return trimesh.creation.box(extents=np.asarray(dims[:3], float))
    if geom in (p.GEOM_CYLINDER, p.GEOM_CAPSULE):
        length, radius = float(dims[0]), float(dims[1])
        sections = 32
        # a polygon circumscribing the circle, so the prism contains the cylinder
        outer = radius / np.cos(np.pi / sections)
        if geom == p.GEOM_CAPSULE:  # the prism around its cylinder and both caps
            length += 2 * radius
        return trimesh.creation.cylinder(outer, length, sections=sections)
    if geom == p.GEOM_MESH:
        mesh = trimesh.load(filename.decode(), force="mesh", process=False)
        return trimesh.Trimesh(
            np.asarray(mesh.vertices) * np.asarray(dims[:3]), process=False
        ).convex_hull
    raise InputError(f"the sphere model cannot cover pybullet geometry type {geom}")


def _net(mesh: Any, step: float) -> np.ndarray:
    """Net points (m, 3) of a convex mesh: its surface subdivided to edges of ``step``
    (every surface point is within ``step`` of one) and an interior grid of ``4 step``
    (so that the parts the net is split into also span the inside)."""
    import trimesh

    v, _ = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=step)
    # every point of a triangle is within its longest edge of each of its corners
    lo, hi = mesh.bounds
    axes = [np.arange(a, b, 4 * step) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    offset = np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0])
    inside = np.all(grid @ mesh.face_normals.T <= offset, axis=1)
    return np.vstack([v, grid[inside]])


def _enclosing_centre(points: np.ndarray, iterations: int = 60) -> np.ndarray:
    """Approximate centre of the smallest ball around ``points`` (Badoiu-Clarkson)."""
    c = points.mean(axis=0)
    for i in range(1, iterations + 1):
        far = points[np.argmax(np.einsum("ij,ij->i", points - c, points - c))]
        c = c + (far - c) / (i + 1)
    return c


def _ball(points: np.ndarray, step: float) -> tuple[np.ndarray, float]:
    """A ball around ``points`` (n, 3): the centre from a subsample (fast), the radius
    from every point plus ``step`` (safe)."""
    sub = points
    if len(points) > 2000:
        sub = points[np.random.default_rng(0).permutation(len(points))[:2000]]
    c = _enclosing_centre(sub)
    d = points - c
    return c, float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d)))) + step


def fit_spheres(points: np.ndarray, count: int, step: float) -> Spheres:
    """Spheres whose union contains ``points`` (n, 3) and everything within ``step`` of them.

    Top-down splitting (deterministic): the part with the largest ball is cut in two
    at the middle of one of its principal axes (the cut whose larger child ball is the
    smallest), until ``count`` parts or no cut shrinks a ball by 3 %. On a long link
    this cuts it into slabs across its axis, whose balls stay close to its
    cross-section (k-means, fitted before, also split a rod along its length and gave
    the UR5e's forearm balls of 75-86 mm radius around a tube about 40 mm thick); each
    part's ball is the smallest around it, its radius the farthest point plus ``step``.
    """
    pts = np.asarray(points, np.float64)
    count = max(1, min(int(count), len(pts)))
    parts = [np.arange(len(pts))]
    balls = [_ball(pts, step)]
    final = [False]
    while len(parts) < count:
        radii = [-np.inf if f else b[1] for b, f in zip(balls, final, strict=True)]
        i = int(np.argmax(radii))
        if radii[i] == -np.inf:
            break
        P = pts[parts[i]]
        best = None
        for axis in np.linalg.svd(P - P.mean(axis=0), full_matrices=False)[2]:
            x = P @ axis
            cut = x <= 0.5 * (x.min() + x.max())
            halves = [parts[i][cut], parts[i][~cut]]
            if min(len(h) for h in halves) < 4:
                continue
            bs = [_ball(pts[h], step) for h in halves]
            worst = max(b[1] for b in bs)
            if best is None or worst < best[2]:
                best = (halves, bs, worst)
        if best is None or best[2] > 0.97 * balls[i][1]:
            final[i] = True  # no cut helps this part: keep its ball
            continue
        parts[i : i + 1], balls[i : i + 1], final[i : i + 1] = best[0], best[1], [False, False]
    return Spheres(np.array([b[0] for b in balls]), np.array([b[1] for b in balls]))


def _count_for(mesh: Any) -> int:
    """How many spheres a shape gets: about one per cell of its two long extents, a cell
    as wide as its short extent (a thin plate needs a grid of spheres, a rod a row);
    :data:`MAX_PER_SHAPE` for a shape longer than :data:`LARGE` (the arm's links, the
    palm), where the fat balls cost the planner most."""
    pts = mesh.vertices - mesh.vertices.mean(axis=0)
    axes = np.linalg.svd(pts, full_matrices=False)[2]
    ext = np.sort(np.ptp(pts @ axes.T, axis=0))[::-1]
    if ext[0] > LARGE:
        return MAX_PER_SHAPE
    cell = max(ext[2], 0.6 * ext[1], 0.01)
    return int(min(MAX_PER_SHAPE, np.ceil(ext[0] / cell) * np.ceil(ext[1] / cell)))


def _cache_dir() -> Path:
    from ..cache import cache_root  # $TACTILEKIT_CACHE_DIR, else the XDG cache

    return cache_root() / "spheres"


def _named_file(filename: bytes) -> bool:
    return bool(filename) and Path(filename.decode()).is_file()


def _unnamed_meshes(client: int, body: int, link: int, shapes: list) -> dict[int, np.ndarray]:
    """Vertices (in the link's inertial frame) of each mesh shape pybullet made itself
    (a URDF cylinder becomes a hull named "unknown_file"), by shape index.

    ``getMeshData`` gives the link's mesh shapes' vertices as one array, in shape order,
    shape transforms applied; it is split evenly when every part is centred on its
    shape's frame (pybullet's primitive hulls are), else the whole array goes to the
    first such shape, whose hull then contains them all (conservative either way).
    """
    meshes = [i for i, sh in enumerate(shapes) if sh[2] == p.GEOM_MESH]
    unnamed = [i for i in meshes if not _named_file(shapes[i][4])]
    if not unnamed:
        return {}
    with quiet_stdout():  # it prints "?" for each shape that is not a mesh
        mesh = p.getMeshData(body, link, physicsClientId=client)
    V = np.asarray(mesh[1], float).reshape(-1, 3)
    if len(meshes) == len(unnamed) and len(V) % len(meshes) == 0:
        n = len(V) // len(meshes)
        parts = {i: V[k * n : (k + 1) * n] for k, i in enumerate(meshes)}
        centred = all(np.allclose(parts[i].mean(axis=0), shapes[i][5], atol=1e-6) for i in meshes)
        if centred:
            return parts
    return {unnamed[0]: V, **{i: np.zeros((0, 3)) for i in unnamed[1:]}}


def link_spheres(client: int, body: int, link: int) -> Spheres:
    """The spheres covering every collision shape of one pybullet link (its URDF frame),
    fitted once and cached by the geometry's content (``~/.cache/tactilekit/spheres``)."""
    shapes = p.getCollisionShapeData(body, link, physicsClientId=client)
    pos, orn = p.getDynamicsInfo(body, link, physicsClientId=client)[3:5]
    inertial = pose_from_quat(np.array(pos), np.array(orn))
    made = _unnamed_meshes(client, body, link, shapes)
    desc = []
    for i, s in enumerate(shapes):
        fn = s[4]
        if i in made:  # pybullet's own hull: its vertices are its content
            content = hashlib.sha1(np.round(made[i], 9).tobytes()).hexdigest()
        else:
            content = hashlib.sha1(Path(fn.decode()).read_bytes()).hexdigest() if fn else ""
        desc.append(
            [
                int(s[2]),
                np.round(s[3], 9).tolist(),
                content,
                *(np.round(s[5], 9).tolist()),
                *(np.round(s[6], 9).tolist()),
            ]
        )
    key = hashlib.sha1(
        json.dumps(
            [_FIT_VERSION, NET_STEP, MAX_PER_SHAPE, LARGE, np.round(inertial, 9).tolist(), desc]
        ).encode()
    ).hexdigest()[:20]
    path = _cache_dir() / f"{key}.npz"
    if path.exists():
        with np.load(path) as z:
            return Spheres(z["centres"], z["radii"])
    centres, radii = [np.zeros((0, 3))], [np.zeros(0)]
    for i, s in enumerate(shapes):
        if i in made:  # vertices already in the inertial frame, shape transform applied
            if not len(made[i]):
                continue
            T = inertial
            mesh = _shape_mesh(int(s[2]), s[3], s[4], made[i])
        else:
            T = inertial @ pose_from_quat(np.array(s[5]), np.array(s[6]))
            if s[2] == p.GEOM_SPHERE:  # exact as it is
                centres.append(T[None, :3, 3])
                radii.append(np.array([float(s[3][0])]))
                continue
            mesh = _shape_mesh(int(s[2]), s[3], s[4])
        fit = fit_spheres(_net(mesh, NET_STEP), _count_for(mesh), NET_STEP)
        centres.append(fit.centres @ T[:3, :3].T + T[:3, 3])
        radii.append(fit.radii)
    out = Spheres(np.vstack(centres), np.concatenate(radii))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(tmp, centres=out.centres, radii=out.radii)
    os.replace(tmp, path)  # atomic: a concurrent process never reads half a file
    return out


def _padded(client: int, body: int, link: int) -> bool:
    """Whether the link gets :data:`CONVEX_MARGIN`: when it has a shape that is not a
    sphere (meshes and the hulls Bullet makes of URDF cylinders carry the margin outside;
    a box needs none, but padding it only costs a millimetre of free space)."""
    shapes = p.getCollisionShapeData(body, link, physicsClientId=client)
    return any(s[2] != p.GEOM_SPHERE for s in shapes)


# -- kinematics -------------------------------------------------------------------------
class _Chain:
    """Batched forward kinematics of a fixed-base pybullet body's revolute chain, read
    from the body itself (so it agrees with pybullet's own link frames)."""

    def __init__(self, client: int, body: int, joint_indices: list[int], links: list[int]):
        n = p.getNumJoints(body, physicsClientId=client)
        saved = [s[0] for s in p.getJointStates(body, list(range(n)), physicsClientId=client)]
        p.resetJointStatesMultiDof(body, list(range(n)), [[0.0]] * n, physicsClientId=client)
        try:
            states = p.getLinkStates(
                body, list(range(n)), computeForwardKinematics=1, physicsClientId=client
            )
        finally:
            p.resetJointStatesMultiDof(
                body, list(range(n)), [[v] for v in saved], physicsClientId=client
            )
        zero = [pose_from_quat(np.array(s[4]), np.array(s[5])) for s in states]
        self.zero = zero  # link frames at q = 0
        bpos, born = p.getBasePositionAndOrientation(body, physicsClientId=client)
        ipos, iorn = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
        base = pose_from_quat(np.array(bpos), np.array(born)) @ np.linalg.inv(
            pose_from_quat(np.array(ipos), np.array(iorn))
        )
        self.base = base
        self.zero.append(base)  # [-1]: the root link
        self.parent, self.offset, self.axis, self.column = [], [], [], []
        for j in range(n):
            info = p.getJointInfo(body, j, physicsClientId=client)
            par = int(info[16])
            T_par = base if par < 0 else zero[par]
            self.parent.append(par)
            self.offset.append(np.linalg.inv(T_par) @ zero[j])
            # pybullet gives the axis in the child's inertial frame, not its link frame
            iorn_j = p.getDynamicsInfo(body, j, physicsClientId=client)[4]
            rot = pose_from_quat(np.zeros(3), np.array(iorn_j))[:3, :3]
            self.axis.append(rot @ np.asarray(info[13], float))
            self.column.append(joint_indices.index(j) if j in joint_indices else -1)
        self.links = list(links)
        self._plan: tuple | None = None  # built on the first call of frames

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (k, L, 3, 3) and origins (k, L, 3) of :attr:`links` at ``q`` (k, j)."""
        F = self.frames_t(q)
        return (
            np.ascontiguousarray(F[:, :3].transpose(3, 0, 2, 1)),
            np.ascontiguousarray(F[:, 3].transpose(2, 0, 1)),
        )

    def frames_t(self, q: np.ndarray) -> np.ndarray:
        """The frames of :attr:`links` at ``q`` (k, j), the configuration last.

        Returns
        -------
        frames : (L, 4, 3, k) float64
            ``[l, c, i]``: row ``i`` of column ``c`` of link ``l``'s rotation (``c`` < 3),
            of its origin (``c`` = 3). Every operation runs on contiguous rows of k
            (numpy's matmul on a stack of 3 x 3 matrices pays a BLAS call per matrix).
        """
        k = len(q)
        if self._plan is None:
            self._plan = self._make_plan()
        order, slot, W, revolute = self._plan
        F = np.empty((len(order), 4, 3, k))
        for n, j in enumerate(order):
            if j < 0:  # the root link: the base frame
                F[n] = self.base[:3].T[:, :, None]
                continue
            par = self.parent[j]
            # the columns of [R X | R X K | R X K^2 | R x] in one product: W^T (c, 3) times
            # the parent's rotation columns (3, 3 k)
            if par < 0:
                P = np.broadcast_to((self.base[:3, :3] @ W[n]).T[:, :, None], (W[n].shape[1], 3, k))
                t_par = self.base[:3, 3, None]
            else:
                Fp = F[slot[par]]
                P = (W[n].T @ Fp[:3].reshape(3, 3 * k)).reshape(W[n].shape[1], 3, k)
                t_par = Fp[3]
            if revolute[n]:
                # Rodrigues: R X (I + sin q K + (1 - cos q) K^2), K the axis's cross matrix
                a = q[:, self.column[j]]
                s, c1 = np.sin(a), 1.0 - np.cos(a)
                F[n, :3] = P[0:3] + s * P[3:6] + c1 * P[6:9]
            else:
                F[n, :3] = P[0:3]
            F[n, 3] = t_par + P[-1]
        return F[[slot[j] for j in self.links]]

    def _make_plan(self) -> tuple[list[int], dict[int, int], list[np.ndarray], list[bool]]:
        """The frames :meth:`frames` computes (parents first) and each one's constant
        factors: its offset X from the parent, X K and X K^2 for a revolute joint, and
        the offset's origin, as columns of one (3, c) matrix."""
        need = set()
        for link in self.links:
            while link >= 0 and link not in need:
                need.add(link)
                link = self.parent[link]
        # the root link (the Panda's is a collision link) is the base frame itself
        order = ([-1] if -1 in self.links else []) + sorted(need)
        slot = {j: n for n, j in enumerate(order)}
        W, revolute = [], []
        for j in order:
            if j < 0:
                W.append(np.zeros((3, 0)))
                revolute.append(False)
                continue
            X = self.offset[j]
            cols = [X[:3, :3]]
            if self.column[j] >= 0:
                a = self.axis[j]
                K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
                cols += [X[:3, :3] @ K, X[:3, :3] @ (K @ K)]
            W.append(np.hstack([*cols, X[:3, 3:4]]))
            revolute.append(self.column[j] >= 0)
        return order, slot, W, revolute


# -- obstacles ---------------------------------------------------------------------------
def _box_distance(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of points (..., 3) in a box's frame to the box (half extents)."""
    d = np.abs(x) - half
    out = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    return out + np.minimum(d.max(axis=-1), 0.0)


def _cylinder_distance(x: np.ndarray, radius: float, half: float) -> np.ndarray:
    """Signed distance of points (..., 3) in a cylinder's frame (axis z) to the cylinder."""
    d = np.stack([np.hypot(x[..., 0], x[..., 1]) - radius, np.abs(x[..., 2]) - half], -1)
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


class _Body:
    """A static pybullet body of boxes and cylinders (the table and its post): exact
    signed distances in numpy."""

    def __init__(self, client: int, body: int):
        # shape frames are relative to the base's inertial frame, which is its pose here
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
        com = pose_from_quat(np.array(pos), np.array(orn))
        self.parts = []
        for s in p.getCollisionShapeData(body, -1, physicsClientId=client):
            T = com @ pose_from_quat(np.array(s[5]), np.array(s[6]))
            inv = np.linalg.inv(T)
            if s[2] == p.GEOM_BOX:
                self.parts.append((inv, "box", np.asarray(s[3][:3], float) / 2))
            elif s[2] == p.GEOM_CYLINDER:
                self.parts.append((inv, "cylinder", (float(s[3][1]), float(s[3][0]) / 2)))
            else:
                raise InputError(f"the sphere model has no distance to pybullet geometry {s[2]}")
        # world-axis boxes around each part: the broad phase
        self.boxes = []
        for inv, kind, prm in self.parts:
            T = np.linalg.inv(inv)
            half = prm if kind == "box" else np.array([prm[0], prm[0], prm[1]])
            ext = np.abs(T[:3, :3]) @ half
            self.boxes.append((T[:3, 3], ext))

    @staticmethod
    def _part_distance(part: tuple, x: np.ndarray) -> np.ndarray:
        inv, kind, prm = part
        # in the points' precision (float32 in the check): mixed precisions are 2x slower
        local = x @ inv[:3, :3].T.astype(x.dtype) + inv[:3, 3].astype(x.dtype)
        if kind == "box":
            return _box_distance(local, prm.astype(x.dtype))
        return _cylinder_distance(local, *prm)


class _ObjectDistance:
    """A lower bound of the distance from world points to the object's pybullet shape.

    Primitives pybullet holds exactly answer with the shape's analytic SDF. A mesh object
    answers from its SDF grid by trilinear interpolation minus that interpolation's
    bound (half a cell diagonal: the SDF is 1-Lipschitz), minus how far pybullet's
    convex hull or V-HACD parts stand out of the true surface (measured on a net of
    their surfaces when the model is built).
    """

    def __init__(self, world: World):
        shape = world.shape
        kind = world.object_collision
        lo, hi = np.asarray(shape.bounds, float)
        self.centre = (lo + hi) / 2
        self.radius = float(np.linalg.norm(hi - lo) / 2)
        self.grid = None
        self.outset = 0.0
        self._sdf = shape.sdf
        from ..geometry.shapes import Box, Cylinder, Ellipsoid, Sphere

        # the signed distance is the exact distance (analytic, or a closest point solved
        # to 1e-12): never below the signed distance to the shape's own bounding box
        # (it contains the shape), which is much cheaper than the elliptic cylinder's
        self.exact = type(shape) in (Box, Cylinder, Ellipsoid, Sphere)
        if self.exact:
            self._frame = np.asarray(shape.geometry_pose, float)
            self._half = np.asarray(shape._local_half_extents(), float)
        if kind in ("sphere", "box", "cylinder"):  # pybullet's primitive is the shape
            return
        if hasattr(shape, "prepare"):  # a MeshShape: read its SDF grid directly
            sdf = shape.prepare()._lazy.sdf
            self.grid = sdf
            self._inv = np.linalg.inv(shape.pose)
            # trilinear interpolation of a 1-Lipschitz field is off by at most half a
            # cell diagonal; nodes off the exact band carry up to 0.3 cells more
            # (docs/geometry.md): half a cell covers it
            self.lipschitz = (0.5 * np.sqrt(3) + 0.5) * sdf.spacing
            # beyond the grid: the distance to the grid's box plus the least distance
            # on its faces (a path to the surface crosses them), no exact query
            v = sdf.grid_values.reshape(sdf.shape)
            faces = [v[0], v[-1], v[:, 0], v[:, -1], v[:, :, 0], v[:, :, -1]]
            self._rim = min(float(f.min()) for f in faces) - self.lipschitz
            self._box = (sdf.origin, sdf.origin + (np.array(sdf.shape) - 1) * sdf.spacing)
        self.outset = self._outset(world)
        self.radius += self.outset

    def _outset(self, world: World) -> float:
        """How far pybullet's object geometry reaches out of the true surface, m (cached
        on disk by the object's mesh and pybullet's parts: 0.7 s a run on a 400-face
        mesh otherwise)."""
        from ..cache import cached_arrays, content_key, file_digest

        c = world.client
        shapes = p.getCollisionShapeData(world.object_id, -1, physicsClientId=c)
        files = [s[4].decode() for s in shapes if s[4] and Path(s[4].decode()).is_file()]
        V, F = mesh_arrays(world.shape)
        key = content_key(
            "outset",
            _FIT_VERSION,
            NET_STEP,
            type(world.shape).__name__,
            V,
            F,
            [file_digest(f) for f in files],
            [[int(s[2]), np.round(s[3], 9).tolist()] for s in shapes],
        )
        got, _ = cached_arrays(
            "spheres", key, lambda: {"outset": np.array(self._measure_outset(files, V))}
        )
        return float(got["outset"])

    def _measure_outset(self, files: list[str], vertices: np.ndarray) -> float:
        import trimesh

        parts = []
        for fn in files:  # V-HACD parts (pybullet names a hull "unknown_file")
            parts.append(np.asarray(trimesh.load(fn, force="mesh", process=False).vertices))
        if not parts:  # a hull built from the shape's own vertices
            parts.append(vertices)
        out = 0.0
        for V in parts:
            hull = trimesh.Trimesh(V, process=False).convex_hull
            v, _ = trimesh.remesh.subdivide_to_size(hull.vertices, hull.faces, max_edge=NET_STEP)
            # the shape's own SDF is exact this close to its surface
            out = max(out, float(np.max(self._sdf(v))) + NET_STEP)
        return max(out, 0.0)

    def lower_bound(self, x: np.ndarray, outset: bool = True) -> np.ndarray:
        """(n,) float64: at most the distance from world points ``x`` (n, 3) to the object."""
        if self.grid is None:
            d = self._sdf(x)
            return d - self.outset if outset else d
        return self.lower_bound_t(np.asarray(x).T, outset)

    def box_bound_t(self, x: np.ndarray) -> np.ndarray:
        """(n,) float64: at most :meth:`lower_bound` of points ``x`` (3, n) for an
        :attr:`exact` shape, to rounding (1e-15 m): the signed distance to its box."""
        R, t = self._frame[:3, :3], self._frame[:3, 3]
        e = np.abs(R.T @ (x.astype(np.float64) - t[:, None]))
        e -= self._half[:, None]
        inside = np.minimum(np.maximum(np.maximum(e[0], e[1]), e[2]), 0.0)
        np.maximum(e, 0.0, out=e)
        d = e[0] * e[0]
        d += e[1] * e[1]
        d += e[2] * e[2]
        np.sqrt(d, out=d)
        d += inside
        d -= self.outset
        return d

    def lower_bound_t(self, x: np.ndarray, outset: bool = True) -> np.ndarray:
        """(n,) float64: :meth:`lower_bound` of points ``x`` (3, n), the coordinate first
        (the same values: every step as before, on contiguous rows)."""
        if self.grid is None:
            return self.lower_bound(np.ascontiguousarray(x.T), outset)
        g = self.grid
        # one product as before (numpy's float64 matmul sums as it did on (n, 3))
        local = self._inv[:3, :3] @ x.astype(np.float64)
        local += self._inv[:3, 3, None]
        gi = local - g.origin[:, None]
        gi /= g.spacing
        top = np.array(g.shape) - 1
        inside = gi[0] >= 0
        for c in range(3):
            if c:
                inside &= gi[c] >= 0
            inside &= gi[c] <= top[c]
        # outside the grid (computed for every point: cheaper than picking them out)
        lo, hi = self._box
        e = np.maximum(lo[:, None] - local, local - hi[:, None])
        np.maximum(e, 0.0, out=e)
        d = e[0] * e[0]
        d += e[1] * e[1]
        d += e[2] * e[2]
        np.sqrt(d, out=d)
        d += self._rim
        idx = np.flatnonzero(inside)
        if len(idx):
            tri = _trilinear(g.grid_values, g.shape, np.take(gi, idx, axis=1))
            tri -= self.lipschitz
            d[idx] = tri
        if outset:
            d -= self.outset
        return d


def _trilinear(values: np.ndarray, shape: tuple[int, int, int], g: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of a C-ordered grid (flat ``values``) at grid coordinates
    ``g`` (3, n)."""
    i0 = [np.minimum(g[c].astype(np.int64), shape[c] - 2) for c in range(3)]
    f = [g[c] - i0[c] for c in range(3)]
    sx, sy = shape[1] * shape[2], shape[2]
    base = i0[0] * sx
    base += i0[1] * sy
    base += i0[2]
    w = [(1 - f[c], f[c]) for c in range(3)]
    out = None
    for dx in (0, 1):
        for dy in (0, 1):
            wxy = w[0][dx] * w[1][dy]
            for dz in (0, 1):
                # (wx wy) wz v, summed in this order, as before
                term = wxy * w[2][dz]
                term *= np.take(values, base + (dx * sx + dy * sy + dz))
                if out is None:
                    out = term
                else:
                    out += term
    return out


# -- neighbours: clearance tables ---------------------------------------------------------
#: Grid points per joint of the clearance tables of links two apart.
TABLE_STEPS = 96
#: Arms whose tables keep the whole-link Lipschitz bound (:class:`_Clearance`), so that
#: their answers, and the paths recorded on them, stay those measured before the model
#: served other arms; every other arm's tables bound sphere by sphere
#: (:class:`_SphereClearance`, tighter: it calls more free, as conservatively).
PLAIN_TABLE_ARMS = ("ur5e",)
#: A per-sphere table (:class:`_SphereClearance`) whose worst bound between nodes fails
#: on more than this fraction of its free nodes is swept again on :data:`FINE_STEPS`.
FINE_WHEN = 0.25
FINE_STEPS = 2 * TABLE_STEPS
#: Grid points of the gripper-wrist_2 table over the last joint.
HAND_TABLE_STEPS = 256
_TABLE_CAP = 0.05  # clearances beyond this are stored as this, m


def _wrap(q: np.ndarray) -> np.ndarray:
    return (q + np.pi) % (2 * np.pi) - np.pi


class _Clearance:
    """pybullet's own clearance between two links whose relative pose depends on one or
    two joints only, tabulated over those joints, with a Lipschitz bound in between.

    Links two apart on the arm (shoulder and forearm, wrist_1 and wrist_3, ...) and the
    gripper and wrist_2 stay a few centimetres apart: spheres, which must contain the
    links, would overlap there on every configuration. Their distance is a function of
    one or two joint angles, so it is measured once on a grid (exactly, by pybullet);
    between grid points it can fall by at most ``rho_i |dq_i| + rho_j |dq_j|``, where
    ``rho`` bounds how far the moving link reaches from each joint's axis.
    """

    def __init__(self, values: np.ndarray, columns: tuple[int, ...], rho: tuple[float, ...]):
        self.values = values
        self.columns = columns
        self.rho = np.asarray(rho)
        self.step = 2 * np.pi / values.shape[0]

    def lower_bound(self, Q: np.ndarray) -> np.ndarray:
        """(k,) float64: at most the clearance at configurations ``Q`` (k, 6), m."""
        return self.lower_bound_wrapped(_wrap(Q) + np.pi)

    def lower_bound_wrapped(self, x: np.ndarray) -> np.ndarray:
        """:meth:`lower_bound` of ``_wrap(Q) + pi`` (k, 6) (wrapped once for every table)."""
        x = x[:, list(self.columns)] / self.step
        n = np.rint(x)
        off = np.abs(x - n) * self.step
        idx = tuple((n.astype(np.int64) % self.values.shape[0]).T)
        return self._bound(self.values[idx], off)

    def _bound(self, values: np.ndarray, off: np.ndarray) -> np.ndarray:
        return values - off @ self.rho


class _SphereClearance(_Clearance):
    """A :class:`_Clearance` of two links whose Lipschitz bound is taken sphere by
    sphere of the moving link: at each grid node, each sphere's part of it is at least
    the larger of pybullet's clearance and the sphere's own clearance to the other
    link's spheres away, and moves by at most its own reach from each joint's axis.

    The whole-link bound charges every point the reach of the link's far end; on a
    long link near its neighbour only at the joint (the UR10e's upper arm over its
    base, 5 mm apart for 0.74 m of reach) that rejects almost everything off the grid.

    ``values`` (steps, steps, s) and ``rho`` (s, 2): per sphere of the moving link.
    """

    def _bound(self, values: np.ndarray, off: np.ndarray) -> np.ndarray:
        return np.min(values - off @ self.rho.T, axis=1)


def _sweep(
    client: int,
    body: int,
    pairs: list[tuple[int, int]],
    joint_of: list[tuple[int, int]],
    steps: int,
) -> np.ndarray:
    """pybullet's clearance of each arm link pair over a grid of its two joints."""
    grid = -np.pi + np.arange(steps) * 2 * np.pi / steps
    out = np.empty((len(pairs), steps, steps))
    for n, ((a, b), (i, j)) in enumerate(zip(pairs, joint_of, strict=True)):
        for u, qi in enumerate(grid):
            p.resetJointState(body, i, float(qi), physicsClientId=client)
            for v, qj in enumerate(grid):
                p.resetJointState(body, j, float(qj), physicsClientId=client)
                pts = p.getClosestPoints(
                    body, body, _TABLE_CAP, linkIndexA=a, linkIndexB=b, physicsClientId=client
                )
                out[n, u, v] = min([_TABLE_CAP] + [pt[8] for pt in pts])
    return out


# -- the model ---------------------------------------------------------------------------
HAND = -2  # group id of the gripper (its spheres ride on tool0)
#: Spheres per group of the broad phase.
GROUP = 6
#: Rejected configurations :meth:`SphereModel.check` remembers (see there).
REMEMBER = 4096
#: A batch of at most this many configurations takes the check's paths with fewer numpy
#: calls (a planner's edges: 8 states, then the rest), a larger one those with less work.
SMALL = 64
#: How much farther than its reach a sphere must be from an exact-distance object's
#: bounding box to go unasked, m: far above the rounding of the distances (1e-7 m in
#: float32), so skipping it changes no answer.
FAR_SLACK = 5e-4


class SphereModel:
    """Batched validity of the arm and gripper of a :class:`World` on spheres.

    The same checks as :func:`tactilekit.sim.collision.collisions` (arm vs table but its
    exempt links, arm vs object, the arm's self-collision pairs, gripper vs table,
    gripper vs arm but the link it is mounted on, gripper vs object unless
    ``hand_object=False``), on spheres that contain the links, so free here means free
    for pybullet. Everything arm-specific comes from ``world.arm`` (an
    :class:`~tactilekit.sim.arm.ArmBody`): its joints, collision links, pairs, mount and
    table-exempt links. The gripper's spheres follow its current finger positions
    (re-read when they change).

    Parameters
    ----------
    world : World
        With an arm.

    Attributes
    ----------
    links : tuple of int
        The arm's collision links (pybullet indices); a group's owner is its position
        here (:data:`HAND` for the gripper).
    pairs : list of (int, int)
        Link pairs checked on spheres (pybullet indices; :data:`HAND` for the gripper);
        the other checked pairs are tabulated (:attr:`neighbours`, the hand tables).
    """

    def __init__(self, world: World):
        if world.arm is None:
            raise InputError("the sphere model needs an arm; this world's gripper is floating")
        self.world = world
        c = world.client
        arm = world.arm
        self.links = tuple(arm.collision_links)
        self._parent = {
            j: int(p.getJointInfo(arm.id, j, physicsClientId=c)[16])
            for j in range(p.getNumJoints(arm.id, physicsClientId=c))
        }
        self._movable = set(arm.joint_indices)
        # links the gripper meets one joint away (its tables), each with that joint
        self._hand_near = []
        for link in self.links:
            if link == arm.mount_link:
                continue
            joints = self._joints_between(link, arm.tool0)
            if joints is not None and len(joints) == 1:
                self._hand_near.append((link, joints[0]))
        extra = [j for _, j in self._hand_near if j not in self.links and j != arm.tool0]
        self.chain = _Chain(c, arm.id, list(arm.joint_indices), [*self.links, arm.tool0, *extra])
        self.arm_spheres = {j: link_spheres(c, arm.id, j) for j in self.links}
        n_hand = p.getNumJoints(world.hand_id, physicsClientId=c)
        self.hand_links = list(range(-1, n_hand))
        self._hand_local = {j: link_spheres(c, world.hand_id, j) for j in self.hand_links}
        self._hand_key: bytes | None = None
        # configurations rejected lately (their bytes), for the exact check that follows
        self._rejected: dict[bytes, None] = {}
        self._rejected_key: tuple | None = None
        self.table = _Body(c, world.table_id) if world.table_id >= 0 else None
        self.object = _ObjectDistance(world)
        self._arm_c = [self.arm_spheres[j].centres for j in self.links]
        # a link of spheres only (the UR5e's base) is exact; the others carry the margin
        self._margin = {j: CONVEX_MARGIN * _padded(c, arm.id, j) for j in self.links}
        self._arm_r = [self.arm_spheres[j].radii + self._margin[j] for j in self.links]
        # the arm's checked pairs: two joints apart, tabulated; farther, on spheres
        self._table_pairs, sphere_pairs = [], []
        for a, b in arm.self_collision_pairs():
            if self._ancestor(b, a):
                a, b = b, a
            joints = self._joints_between(a, b)
            if joints is not None and len(joints) == 2:
                self._table_pairs.append(((a, b), (joints[0], joints[1])))
            else:
                sphere_pairs.append(tuple(sorted((a, b))))
        near = {link for link, _ in self._hand_near}
        hand_pairs = [(a, HAND) for a in self.links if a != arm.mount_link and a not in near]
        self.pairs = sorted(sphere_pairs) + hand_pairs
        self.neighbours = self._arm_tables()
        self._hand_tables: list[_Clearance] = []

    # -- the arm's tree ---------------------------------------------------------------
    def _ancestor(self, a: int, b: int) -> bool:
        """Whether link ``a`` is ``b`` or on its way to the root."""
        while b != a and b >= 0:
            b = self._parent[b]
        return b == a

    def _joints_between(self, a: int, b: int) -> list[int] | None:
        """The movable joints from ancestor link ``a`` down to link ``b``, nearest ``a``
        first (a pybullet joint is numbered as its child link); None: ``a`` is not an
        ancestor of ``b``."""
        if not self._ancestor(a, b):
            return None
        out = []
        while b != a:
            if b in self._movable:
                out.append(b)
            b = self._parent[b]
        return out[::-1]

    def _cached(self, name: str, key: bytes, compute: Any) -> np.ndarray:
        """An array cached on disk under ``name-sha1(key)`` (written atomically)."""
        path = _cache_dir() / f"{name}-{hashlib.sha1(key).hexdigest()[:20]}.npy"
        if path.exists():
            return np.load(path)
        values = compute()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npy")
        np.save(tmp, values)
        os.replace(tmp, path)
        return values

    def _arm_tables(self) -> list[_Clearance]:
        """Clearance tables of the arm's pairs two joints apart (cached on disk, keyed by
        the arm's URDF, the pairs and their links' spheres)."""
        w, ch = self.world, self.chain
        pairs = [ab for ab, _ in self._table_pairs]
        joints = [ij for _, ij in self._table_pairs]
        if not pairs:
            return []
        spheres = b"".join(
            self.arm_spheres[j].centres.tobytes() + self.arm_spheres[j].radii.tobytes()
            for ab in pairs
            for j in ab
        )
        key = (
            Path(w.arm.spec.urdf_path()).read_bytes()
            + f"{_FIT_VERSION}-{TABLE_STEPS}-{pairs}-{joints}".encode()
            + hashlib.sha1(spheres).digest()
        )

        def sweep(pairs: list, joints: list, steps: int) -> np.ndarray:
            q0 = w.arm.q.copy()
            try:
                return _sweep(w.client, w.arm.id, pairs, joints, steps)
            finally:
                w.set_arm(q0)

        values = self._cached("clearance", key, lambda: sweep(pairs, joints, TABLE_STEPS))
        refine = w.arm.spec.name not in PLAIN_TABLE_ARMS
        out = []
        for n, ((a, b), (i, j)) in enumerate(zip(pairs, joints, strict=True)):
            # how far b reaches from joint j's axis (through link j's origin), and from
            # joint i's (through link i's origin, |link j - link i| farther at most)
            s = self.arm_spheres[b]
            to_j = np.linalg.inv(ch.zero[j]) @ ch.zero[b]
            c = s.centres if b == j else s.centres @ to_j[:3, :3].T + to_j[:3, 3]
            link_ij = (np.linalg.inv(ch.zero[i]) @ ch.zero[j])[:3, 3]
            cols = (ch.column[i], ch.column[j])
            if refine:
                r = s.radii + self._margin[b]
                # a sphere's points from axis j, and from axis i: link j's origin from
                # axis i plus the points from link j's origin
                ai, aj = (
                    ch.axis[i] / np.linalg.norm(ch.axis[i]),
                    ch.axis[j] / np.linalg.norm(ch.axis[j]),
                )
                from_j = np.linalg.norm(c - np.outer(c @ aj, aj), axis=1) + r
                from_i = (
                    np.linalg.norm(link_ij - (link_ij @ ai) * ai) + np.linalg.norm(c, axis=1) + r
                )
                # turning b about axis i by d is turning a about it by -d: a point of b
                # comes no nearer a than a's farthest point from that axis moves (the
                # UR10e's base, 0.1 m around the pan axis, under a 0.3 m shoulder)
                sa = self.arm_spheres[a]
                to_i = np.linalg.inv(ch.zero[a]) @ ch.zero[i]
                axis_a = to_i[:3, :3] @ ai
                rel = sa.centres - to_i[:3, 3]
                a_reach = float(
                    np.max(
                        np.linalg.norm(rel - np.outer(rel @ axis_a, axis_a), axis=1)
                        + sa.radii
                        + self._margin[a]
                    )
                )
                rho = np.stack([np.minimum(from_i, a_reach), from_j], 1)
                # the per-sphere values are cached too (1-3 s a build otherwise)
                V = self._cached(
                    "clearance",
                    key + f"-spheres-{TABLE_STEPS}-{(a, b)}".encode(),
                    lambda t=values[n], a=a, b=b, cols=cols: self._sphere_values(t, a, b, cols),
                )
                # a table whose bound half a cell off its nodes fails where the nodes
                # are free, on much of the grid, is swept again on a finer one
                half = np.pi / TABLE_STEPS
                worst = np.min(V - half * rho.sum(axis=1), axis=2)
                if np.mean((worst < SAFETY) & (values[n] > SAFETY)) > FINE_WHEN:
                    fine = self._cached(
                        "clearance",
                        key + f"-fine-{FINE_STEPS}-{(a, b)}".encode(),
                        lambda ab=(a, b), ij=(i, j): sweep([ab], [ij], FINE_STEPS)[0],
                    )
                    V = self._cached(
                        "clearance",
                        key + f"-spheres-{FINE_STEPS}-{(a, b)}".encode(),
                        lambda t=fine, a=a, b=b, cols=cols: self._sphere_values(t, a, b, cols),
                    )
                out.append(_SphereClearance(V, cols, rho))
                continue
            rho_j = float(np.max(np.linalg.norm(c, axis=1) + s.radii + self._margin[b]))
            rho_i = float(np.linalg.norm(link_ij)) + rho_j
            out.append(_Clearance(values[n], cols, (rho_i, rho_j)))
        return out

    def _sphere_values(
        self, table: np.ndarray, a: int, b: int, cols: tuple[int, int]
    ) -> np.ndarray:
        """(steps, steps, s): per sphere of link ``b`` and grid node of joints ``cols``,
        the larger of pybullet's clearance of the links and the sphere's to ``a``'s."""
        ch, steps = self.chain, table.shape[0]
        grid = -np.pi + np.arange(steps) * 2 * np.pi / steps
        Q = np.zeros((steps * steps, self.world.arm.dof))
        Q[:, cols[0]] = np.repeat(grid, steps)
        Q[:, cols[1]] = np.tile(grid, steps)
        ia, ib = ch.links.index(a), ch.links.index(b)
        sa, sb = self.arm_spheres[a], self.arm_spheres[b]
        ra, rb = sa.radii + self._margin[a], sb.radii + self._margin[b]
        out = np.empty((len(Q), len(rb)))
        for lo in range(0, len(Q), 512):  # bounded temporaries
            R, t = ch.frames(Q[lo : lo + 512])
            xa = np.einsum("kij,nj->kni", R[:, ia], sa.centres) + t[:, ia, None]
            xb = np.einsum("kij,nj->kni", R[:, ib], sb.centres) + t[:, ib, None]
            d = np.linalg.norm(xb[:, :, None] - xa[:, None], axis=-1) - ra - rb[:, None]
            out[lo : lo + 512] = d.min(axis=2)
        return np.maximum(out.reshape(steps, steps, -1), table[:, :, None])

    def _hand_clearance(self, link: int, joint: int) -> _Clearance:
        """The gripper's clearance to arm ``link`` over ``joint`` (the one between them),
        at the current fingers."""
        w, ch = self.world, self.chain
        q0 = w.arm.q.copy()
        grid = -np.pi + np.arange(HAND_TABLE_STEPS) * 2 * np.pi / HAND_TABLE_STEPS
        values = np.empty(HAND_TABLE_STEPS)
        try:
            for u, v in enumerate(grid):
                q = q0.copy()
                q[ch.column[joint]] = v
                w.set_arm(q)
                pts = p.getClosestPoints(
                    w.hand_id, w.arm.id, _TABLE_CAP, linkIndexB=link, physicsClientId=w.client
                )
                values[u] = min([_TABLE_CAP] + [pt[8] for pt in pts])
        finally:
            w.set_arm(q0)
        hc, hr = self._hand_c, self._hand_r
        # tool0 -> the joint's child link (the joint's own frame) is fixed
        R, t = ch.frames(np.zeros((1, w.arm.dof)))
        J, T0 = ch.links.index(joint), ch.links.index(w.arm.tool0)
        rel_R = R[0, J].T @ R[0, T0]
        rel_t = R[0, J].T @ (t[0, T0] - t[0, J])
        rho = float(np.max(np.linalg.norm(hc @ rel_R.T + rel_t, axis=1) + hr))
        return _Clearance(values, (ch.column[joint],), (rho,))

    def _hand(self) -> tuple[np.ndarray, np.ndarray]:
        """The gripper's spheres in the tool0 frame at its current finger positions."""
        w = self.world
        key = w.hand_q.tobytes()
        if key != self._hand_key:
            poses = w.hand_link_poses(self.hand_links)
            # the gripper's root sits at tool0 @ flange @ mount
            to_tool0 = w.arm.spec.flange_pose() @ w.gripper.mount() @ np.linalg.inv(w.hand_base)
            cs, rs = [], []
            for T, j in zip(poses, self.hand_links, strict=True):
                s = self._hand_local[j]
                M = to_tool0 @ T
                cs.append(s.centres @ M[:3, :3].T + M[:3, 3])
                rs.append(s.radii)
            self._hand_c, self._hand_r = np.vstack(cs), np.concatenate(rs)
            self._hand_key = key
            self._hand_tables = [self._hand_clearance(a, j) for a, j in self._hand_near]
            self._pack(cs, rs)
        return self._hand_c, self._hand_r

    def _pack(self, hand_c: list[np.ndarray], hand_r: list[np.ndarray]) -> None:
        """Groups of at most :data:`GROUP` spheres (a link, or a part of one), padded to one
        array, with a bounding sphere each: the broad phase tests groups, the narrow phase
        the spheres of the groups that pass, all in one call per test."""
        entries = []  # (frame index, owner, centres, radii)
        tool0 = len(self.links)  # the chain's frame of tool0
        for i in range(len(self.links)):
            entries.append((i, i, self._arm_c[i], self._arm_r[i]))
        for c, r in zip(hand_c, hand_r, strict=True):
            if len(r):
                entries.append((tool0, HAND, c, r))
        frame, owner, C, Rr, Gc, GR = [], [], [], [], [], []
        for fi, who, c, r in entries:
            order = np.argsort(c @ np.linalg.svd(c - c.mean(0))[2][0]) if len(r) > 1 else [0]
            for part in np.array_split(np.asarray(order), int(np.ceil(len(r) / GROUP))):
                cc, rr = c[part], r[part]
                centre = _enclosing_centre(cc)
                pad = GROUP - len(rr)
                frame.append(fi)
                owner.append(who)
                C.append(np.vstack([cc, np.repeat(centre[None], pad, 0)]))
                Rr.append(np.concatenate([rr, np.full(pad, -1.0)]))
                Gc.append(centre)
                GR.append(float(np.max(np.linalg.norm(cc - centre, axis=1) + rr)))
        self._frame, self._owner = np.array(frame), np.array(owner)
        self._C, self._Rr, self._Gc, self._GR = (
            np.array(C),
            np.array(Rr),
            np.array(Gc),
            np.array(GR),
        )
        # float32 throughout the check: the rotations are float32, and numpy's einsum or
        # matmul on mixed precisions converts on the fly, several times slower
        self._C32 = self._C.astype(np.float32)
        self._Gc32 = self._Gc.astype(np.float32)
        # the check's layout: a coordinate first, the configuration last (contiguous)
        self._Ct = np.ascontiguousarray(self._C32.transpose(2, 0, 1), np.float64)
        self._Gc64 = self._Gc32.astype(np.float64)  # float32 values, for _rotate
        self._frame_groups = [(int(fi), np.flatnonzero(self._frame == fi)) for fi in
                              np.unique(self._frame)]  # fmt: skip
        self._object_c32 = self.object.centre.astype(np.float32)
        self._limits_at: dict[float, _Limits] = {}  # by margin
        self._is_hand = self._owner == HAND
        exempt = [self.links.index(j) for j in self.world.arm.table_exempt_links]
        self._on_table = ~np.isin(self._owner, exempt)
        # the owners' pairs checked on spheres (an owner is a link's position in
        # self.links, the gripper HAND): one orientation each, the gripper's (link, HAND)
        L = len(self.links)
        pos = {j: i for i, j in enumerate(self.links)} | {HAND: L}
        table = np.zeros((L + 1, L + 1), bool)
        for x, y in self.pairs:
            table[pos[x], pos[y]] = True
        code = np.where(self._owner == HAND, L, self._owner)
        a, b = np.meshgrid(np.arange(len(owner)), np.arange(len(owner)), indexing="ij")
        a, b = a.ravel(), b.ravel()
        oa, ob = self._owner[a], self._owner[b]
        keep = table[code[a], code[b]]
        self._pa, self._pb = a[keep], b[keep]
        # the owners' pairs (link with link, gripper with link): the first broad phase
        owners = [*range(len(self.links)), HAND]
        pairs = sorted({(int(oa[i]), int(ob[i])) for i in np.flatnonzero(keep)})
        self._owner_pair = np.array([pairs.index((int(x), int(y))) for x, y in
                                     zip(oa[keep], ob[keep], strict=True)])  # fmt: skip
        idx = {o: np.flatnonzero(self._owner == o) for o in owners}
        self._oa = np.array([idx[x][0] for x, _ in pairs], np.int64)  # a group of each
        self._ob = np.array([idx[y][0] for _, y in pairs], np.int64)  # side, for its frame
        cen, rad = {}, {}
        for o in owners:
            g = idx[o]
            c = _enclosing_centre(self._Gc[g])
            cen[o], rad[o] = c, float(np.max(np.linalg.norm(self._Gc[g] - c, axis=1) + self._GR[g]))
        self._owner_c = (
            np.array([cen[x] for x, _ in pairs], np.float32).reshape(-1, 3),
            np.array([cen[y] for _, y in pairs], np.float32).reshape(-1, 3),
        )
        self._owner_r = np.array([rad[x] + rad[y] for x, y in pairs])
        # each owner's bounding sphere once, in its frame (the pairs index them)
        used = sorted({o for pair in pairs for o in pair})
        self._own_frame = np.array([self._frame[idx[o][0]] for o in used], np.int64)
        self._own_c = np.array([cen[o] for o in used], np.float32).reshape(-1, 3)
        self._own_a = np.array([used.index(x) for x, _ in pairs], np.int64)
        self._own_b = np.array([used.index(y) for _, y in pairs], np.int64)
        # per owners' pair: its groups on each side and their pairs' indices (every
        # group of one owner with every group of the other is a pair)
        at = {(int(x), int(y)): n for n, (x, y) in enumerate(zip(self._pa, self._pb, strict=True))}
        self._owner_blocks = []
        for x, y in pairs:
            ga, gb = idx[x], idx[y]
            P = np.array([[at[int(i), int(j)] for j in gb] for i in ga], np.int64)
            self._owner_blocks.append((ga, gb, P))

    def check(self, q: np.ndarray, hand_object: bool = True, margin: float = 0.0) -> np.ndarray:
        """(k,) bool: True where the configuration ``q`` (k, j) is surely collision-free.

        Rows outside the joint limits or not finite are invalid (never an error).
        ``margin`` (m) counts near misses as collisions, as in pybullet's check.
        """
        Q = configurations(q, self.world.arm.dof)
        ok = self.world.arm.inside_limits(Q)
        idx = np.flatnonzero(ok)
        if not len(idx):
            return ok
        # A planner confirms the states this model rejects one by one with
        # collision.is_valid, whose screen asks this model about each again: answer
        # those from the last rejections (the same answer, without numpy's 1-3 ms of
        # per-call overhead). Keyed by the fingers, which change the gripper's spheres.
        key = (bool(hand_object), float(margin), self.world.hand_q.tobytes())
        if key != self._rejected_key:
            self._rejected.clear()
            self._rejected_key = key
        if len(idx) <= 8 and all(Q[i].tobytes() in self._rejected for i in idx):
            ok[idx] = False
            return ok
        free = self._free(Q[idx], hand_object, margin + SAFETY)
        ok[idx] = free
        for i in idx[~free][-REMEMBER:]:
            self._rejected[Q[i].tobytes()] = None
        if len(self._rejected) > 2 * REMEMBER:  # keep the latest (dicts keep order)
            self._rejected = dict.fromkeys(list(self._rejected)[-REMEMBER:])
        return ok

    def _limits(self, margin: float) -> _Limits:
        """The thresholds of every test at ``margin`` (cached: a planner asks at one or
        two margins)."""
        got = self._limits_at.get(margin)
        if got is None:
            if len(self._limits_at) > 8:
                self._limits_at.clear()
            got = self._limits_at[margin] = _Limits(self, margin)
        return got

    def _spheres(self, T: np.ndarray, kk: np.ndarray, gg: np.ndarray) -> np.ndarray:
        """World centres (3, n, GROUP) float32 of groups ``gg`` at configurations ``kk``
        (columns of the frames ``T``, (L, 4, 3, k): float32 values held in float64)."""
        k = T.shape[-1]
        # the 12 numbers of each (configuration, group)'s frame, a row per number
        M = np.take(T, (self._frame[gg] * 12 + _TWELVE) * k + kk)  # [3 c + i] = R[i, c], t
        t = M[9:].astype(np.float32)
        return _rotate(M, np.take(self._Ct, gg, axis=1), t, (slice(None), None))

    def _free(self, Q: np.ndarray, hand_object: bool, margin: float) -> np.ndarray:
        """(k,) bool: the configurations ``Q`` (k, j) inside the limits that are free.

        The tests run from the cheapest and most often failing (the tables, the table
        top) to the dearest (the sphere pairs), each on the configurations no earlier
        one failed: a configuration is free when every test passes, so the order
        changes no answer, only the work.
        """
        k = len(Q)
        self._hand()
        lim = self._limits(margin)
        # the pairs two joints apart and the gripper one from a link: tables, no spheres
        live = np.arange(k)  # the rows of Q no test has failed yet
        x = _wrap(Q) + np.pi
        for tab in [*self.neighbours, *self._hand_tables]:
            keep = np.flatnonzero(tab.lower_bound_wrapped(x) >= margin)
            if len(keep) < len(live):
                live, x = live[keep], x[keep]
                if not len(live):
                    return np.zeros(k, bool)
        # float32 from here: ample for a few millimetres of margin at a metre's reach
        # (1e-7 m); the frames' float32 values are held in float64 for _rotate
        T = self.chain.frames_t(Q[live]).astype(np.float32).astype(np.float64)
        Cw = self._group_centres(T)
        stages = [
            *(lambda T, Cw, b=b: self._table_hits(T, Cw, lim, b) for b in range(len(lim.table))),
            lambda T, Cw: self._object_hits(T, Cw, lim, hand_object),
            lambda T, Cw: self._self_hits(T, Cw, lim),
        ]
        for stage in stages:
            bad = stage(T, Cw)
            if bad.any():
                keep = np.flatnonzero(~bad)
                live, T, Cw = live[keep], T[..., keep], Cw[..., keep]
                if not len(live):
                    break
        free = np.zeros(k, bool)
        free[live] = True
        return free

    def _group_centres(self, T: np.ndarray) -> np.ndarray:
        """(3, G, k) float32: the groups' bounding-sphere centres in the world."""
        if T.shape[-1] <= SMALL:  # few configurations: every group at once (fewer calls)
            F = T[self._frame].reshape(len(self._frame), 12, -1).transpose(1, 0, 2)
            return _rotate(F, self._Gc64.T[:, :, None], F[9:].astype(np.float32), ...)
        Cw = np.empty((3, len(self._frame), T.shape[-1]), np.float32)
        for fi, g in self._frame_groups:
            F = T[fi].reshape(12, -1)
            Cw[:, g] = _rotate(F, self._Gc64[g].T[:, :, None], F[9:].astype(np.float32), ...)
        return Cw

    def _block_pairs(
        self, Cw: np.ndarray, lim: _Limits, near: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The groups' pairs (their indices, and the configurations') whose bounding
        spheres overlap where their owners' do: for each owners' pair near, its groups'
        pairs at the configurations where it is, one dense block (groups of one x groups
        of the other x configurations)."""
        pp, kk = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for o, (ga, gb, P) in enumerate(self._owner_blocks):
            kp = np.flatnonzero(near[o])
            if not len(kp):
                continue
            A, B = Cw[:, ga[:, None], kp], Cw[:, gb[:, None], kp]
            g = A[0][:, None] - B[0][None]
            d2 = g * g
            g = A[1][:, None] - B[1][None]
            d2 += g * g
            g = A[2][:, None] - B[2][None]
            d2 += g * g
            a, b, n = np.nonzero(d2 < lim.block_r2[o])
            pp.append(P[a, b])
            kk.append(kp[n])
        return np.concatenate(pp), np.concatenate(kk)

    def _pair_near(self, Cw: np.ndarray, lim: _Limits, near: np.ndarray) -> np.ndarray:
        """(pairs, k) bool: the groups' pairs whose bounding spheres overlap where their
        owners' do, every pair at once."""
        gap = np.take(Cw, self._pa, axis=1)
        gap -= np.take(Cw, self._pb, axis=1)
        d2 = gap[0] * gap[0]
        d2 += gap[1] * gap[1]
        d2 += gap[2] * gap[2]
        close = d2 < lim.group_r2[:, None]
        close &= near[self._owner_pair]
        return close

    def _table_hits(self, T: np.ndarray, Cw: np.ndarray, lim: _Limits, b: int) -> np.ndarray:
        """(k,) bool: configurations whose spheres reach into part ``b`` of the table."""
        centre, reach, part = lim.table[b]
        near = np.abs(Cw[0] - centre[0]) < reach[:, 0, None]
        near &= np.abs(Cw[1] - centre[1]) < reach[:, 1, None]
        near &= np.abs(Cw[2] - centre[2]) < reach[:, 2, None]
        near &= self._on_table[:, None]
        gg, kk = np.nonzero(near)
        bad = np.zeros(T.shape[-1], bool)
        if len(kk):
            d = _part_distance_t(part, lim.table_frames[b], self._spheres(T, kk, gg))
            bad[kk[np.any(d < lim.sphere32[gg], axis=1)]] = True
        return bad

    def _object_hits(self, T: np.ndarray, Cw: np.ndarray, lim: _Limits, hand: bool) -> np.ndarray:
        """(k,) bool: configurations whose spheres reach the object (the gripper's only
        when ``hand``)."""
        c = self._object_c32
        gx, gy, gz = Cw[0] - c[0], Cw[1] - c[1], Cw[2] - c[2]
        d2 = gx * gx
        d2 += gy * gy
        d2 += gz * gz
        near = d2 < lim.object_r2[:, None]
        if not hand:
            near &= ~self._is_hand[:, None]
        gg, kk = np.nonzero(near)
        bad = np.zeros(T.shape[-1], bool)
        if not len(kk):
            return bad
        X = self._spheres(T, kk, gg)
        if not self.object.exact:
            d = self.object.lower_bound_t(X.reshape(3, -1)).reshape(len(kk), -1)
            bad[kk[np.any(d < lim.sphere[gg], axis=1)]] = True
            return bad
        # an exact distance is at least the distance to the shape's box: a sphere
        # farther from the box than its reach plus FAR_SLACK cannot touch, and is not
        # asked (FAR_SLACK is far above the rounding of either distance)
        X = X.reshape(3, -1)
        reach = lim.sphere[gg].reshape(-1)
        ask = np.flatnonzero(self.object.box_bound_t(X) < reach + FAR_SLACK)
        if len(ask):
            d = self.object.lower_bound_t(np.take(X, ask, axis=1))
            touch = ask[d < np.take(reach, ask)]
            bad[kk[touch // GROUP]] = True
        return bad

    def _self_hits(self, T: np.ndarray, Cw: np.ndarray, lim: _Limits) -> np.ndarray:
        """(k,) bool: configurations with two of the non-adjacent pairs' spheres
        overlapping: the owners' bounding spheres, then the groups', then every sphere
        pair of the groups near."""
        k = T.shape[-1]
        F = T[self._own_frame].astype(np.float32)  # (o, 4, 3, k)
        c = self._own_c
        W = np.empty((3, len(c), k), np.float32)  # the owners' centres in the world
        for i in range(3):
            W[i] = c[:, 0, None] * F[:, 0, i]
            W[i] += c[:, 1, None] * F[:, 1, i]
            W[i] += c[:, 2, None] * F[:, 2, i]
            W[i] += F[:, 3, i]
        gap = W[:, self._own_a] - W[:, self._own_b]
        d2 = gap[0] * gap[0]
        d2 += gap[1] * gap[1]
        d2 += gap[2] * gap[2]
        near = d2 < lim.owner_r2[:, None]  # (owner pairs, k)
        bad = np.zeros(k, bool)
        if k <= SMALL:  # few configurations: every pair in one block (fewer calls)
            pp, kk = np.nonzero(self._pair_near(Cw, lim, near))
        else:
            pp, kk = self._block_pairs(Cw, lim, near)
        if not len(kk):
            return bad
        for lo in range(0, len(kk), 20_000):  # bounded temporaries
            ks, ps = kk[lo : lo + 20_000], pp[lo : lo + 20_000]
            xa, xb = self._spheres(T, ks, self._pa[ps]), self._spheres(T, ks, self._pb[ps])
            diff = xa[0][:, :, None] - xb[0][:, None]
            dd = diff * diff
            diff = xa[1][:, :, None] - xb[1][:, None]
            dd += diff * diff
            diff = xa[2][:, :, None] - xb[2][:, None]
            dd += diff * diff
            close = dd < lim.pair_r2[ps]
            bad[ks[close.reshape(len(ks), -1).any(axis=1)]] = True
        return bad


#: The rows of a frame's 12 numbers in :meth:`SphereModel._spheres`' gather.
_TWELVE = np.arange(12)[:, None]


def _rotate(M: np.ndarray, C: np.ndarray, t: np.ndarray, ax: Any) -> np.ndarray:
    """(3, ...) float32: ``R C + t`` rounded as numpy's float32 matmul rounds it.

    ``M`` (12, ...) holds ``R[i, c]`` at ``3 c + i`` (float32 values in float64), ``C``
    (3, ...) the points (the same), ``t`` (3, ...) float32 the origin; ``M[j][ax]``
    broadcasts against ``C[c]``. The products this replaces went through OpenBLAS's
    sgemm, which sums the three products with fused multiply-adds: each partial sum is
    rounded to float32 once, after its exact product is added. A product of two float32
    numbers is exact in float64, so so is each step here before its one rounding (a
    float64 rounding of the step first could only matter on an exact tie): the
    answers are the batched matmul's, bit for bit (tests/sim/test_spheres.py), and no
    stack of 3 x 3 matrices pays a BLAS call each.
    """
    out = np.empty((3, *np.broadcast_shapes(M[0][ax].shape, C[0].shape)), np.float32)
    for i in range(3):
        x = out[i]
        np.multiply(M[i][ax], C[0], out=x, casting="same_kind")
        np.add(M[3 + i][ax] * C[1], x, out=x, casting="same_kind")
        np.add(M[6 + i][ax] * C[2], x, out=x, casting="same_kind")
        x += t[i][ax]
    return out


def _up32(x: np.ndarray) -> np.ndarray:
    """The least float32 at or above each of ``x`` (float64): for a float32 ``a``,
    ``a < x`` exactly when ``a < _up32(x)``, so a float64 threshold becomes float32
    without changing one comparison (numpy compared a float32 array with a float64
    one by converting the float32 array, on every call)."""
    x = np.asarray(x, np.float64)
    y = x.astype(np.float32)
    return np.where(y < x, np.nextafter(y, np.float32(np.inf)), y).astype(np.float32)


class _Limits:
    """The thresholds of :meth:`SphereModel._free`'s tests at one margin, each the
    value the tests compared against before (float32 where the compared distance is,
    by :func:`_up32`)."""

    def __init__(self, model: SphereModel, margin: float):
        GR = model._GR + margin
        parts = (
            []
            if model.table is None
            else list(zip(model.table.boxes, model.table.parts, strict=True))
        )
        self.table = [
            (centre.astype(np.float32), (half + GR[:, None]).astype(np.float32), part)
            for (centre, half), part in parts
        ]
        self.table_frames = [_part_frame(part) for _, part in parts]
        self.sphere = model._Rr + margin  # (G, GROUP): a sphere's reach, m
        self.sphere32 = _up32(self.sphere)  # against the table's float32 distances
        self.object_r2 = ((model.object.radius + GR) ** 2).astype(np.float32)
        self.owner_r2 = _up32((model._owner_r + margin) ** 2)
        pa, pb = model._pa, model._pb
        self.group_r2 = _up32((GR[pa] + GR[pb] - margin) ** 2)
        self.block_r2 = [self.group_r2[P][:, :, None] for _, _, P in model._owner_blocks]
        r = model._Rr[pa][:, :, None] + model._Rr[pb][:, None] + margin
        # a padding sphere (radius -1) never touches: -1 is below every squared distance
        self.pair_r2 = np.where(r > 0, _up32(np.maximum(r, 0.0) ** 2), np.float32(-1.0))


def _part_frame(part: tuple) -> tuple[np.ndarray | None, np.ndarray]:
    """A table part's float32 rotation as :func:`_rotate`'s ``M`` (None for an upright
    part: x 1 + 0 + 0 is x) and its float32 origin."""
    inv = part[0]
    R, t = inv[:3, :3].astype(np.float32), inv[:3, 3].astype(np.float32)
    return (None if np.array_equal(R, np.eye(3)) else R.astype(np.float64).T.reshape(9)), t


def _part_distance_t(part: tuple, frame: tuple, x: np.ndarray) -> np.ndarray:
    """:meth:`_Body._part_distance` of points ``x`` (3, ...) float32, coordinate first
    (``frame``: the part's :func:`_part_frame`)."""
    _, kind, prm = part
    M, t = frame
    if M is None:
        local = [x[i] + t[i] for i in range(3)]
    else:
        local = list(_rotate(M, x.astype(np.float64), t, ...))
    if kind == "box":
        h = prm.astype(np.float32)
        d = [np.abs(local[i]) - h[i] for i in range(3)]
    else:
        radius, half = prm
        d = [np.hypot(local[0], local[1]) - radius, np.abs(local[2]) - half]
    out = np.maximum(d[0], 0.0)
    out *= out
    inside = d[0]
    for e in d[1:]:
        m = np.maximum(e, 0.0)
        out += m * m
        inside = np.maximum(inside, e)
    return np.sqrt(out) + np.minimum(inside, 0.0)
