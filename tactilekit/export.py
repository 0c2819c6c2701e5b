"""Results as files other tools open: contact and belief clouds (PLY) and a belief mesh.

Clouds are binary PLY with normals and per-point fields (``interaction``, ``time``), read
by trimesh, MeshLab, Blender, Open3D and CloudCompare. The mesh is a watertight surface
of a belief: marching cubes (PyMCubes) over a signed distance fitted to the belief's
oriented points, cleaned and checked with trimesh.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .cloud_io import write_cloud
from .errors import ExecutionError, InputError
from .fileio import atomic_write
from .types import Belief, TactileCloud

#: Grid cells along the belief's longest side: 48 builds a 2048-point mesh in about 0.5 s
#: within 0.1 mm of the points (64 doubles the time for no measurable gain).
MESH_RESOLUTION = 48
#: Nearest oriented points averaged into each grid value: enough to smooth one noisy
#: normal away, few enough to keep thin parts.
_MESH_K = 8
#: A point farther off the plane of its ``_MESH_K`` nearest than the median point by this
#: many robust deviations (and by a whole spacing) is a stray, left out of the mesh.
STRAY_DEVIATIONS = 3.0
MESH_SUFFIXES = (".ply", ".obj")


def belief_normals(belief: Belief) -> np.ndarray:
    """The completer's normals of ``belief``, or ones estimated from its points.

    Returns
    -------
    normals : (m, 3) float64
    """
    from .completion import estimate_normals

    if belief.normals is not None and np.any(belief.normals):
        return belief.normals
    return estimate_normals(belief.points)


def write_contacts(path: str | Path, cloud: TactileCloud) -> None:
    """``cloud`` as PLY: x y z, nx ny nz, ``interaction`` (touch index, int) and ``time`` (s)."""
    write_cloud(
        path,
        cloud.points,
        cloud.normals,
        {"interaction": cloud.interaction.astype(np.int32), "time": cloud.time},
    )


def write_belief(path: str | Path, belief: Belief) -> None:
    """``belief`` as PLY with normals (estimated where the completer gives none)."""
    write_cloud(path, belief.points, belief_normals(belief))


def write_beliefs(path: str | Path, beliefs: Sequence[tuple[int, Belief]]) -> None:
    """Every ``(interaction, belief)`` in one PLY, told apart by an ``interaction`` field."""
    if not beliefs:
        raise ValueError("no beliefs to write")
    pts = np.concatenate([b.points for _, b in beliefs])
    nrm = np.concatenate([belief_normals(b) for _, b in beliefs])
    index = np.concatenate([np.full(len(b.points), i, np.int32) for i, b in beliefs])
    write_cloud(path, pts, nrm, {"interaction": index})


def not_stray(points: np.ndarray, k: int = _MESH_K) -> np.ndarray:
    """Which ``points`` lie in the belief's surface layer rather than scattered off it.

    A one-step diffusion sample scatters a few per cent of its points off its surface
    layer; meshed, each raises a spike or a tube. A point's height is its distance to the
    plane of its ``k`` nearest (a least-squares fit), in units of the points' median
    spacing. It is a stray when that height is above the median's by
    :data:`STRAY_DEVIATIONS` median absolute deviations (scaled to a normal's sigma) and
    by a whole spacing. A sparse but smooth region is not off its plane, so it is kept.

    Parameters
    ----------
    points : (n, 3) float64

    Returns
    -------
    keep : (n,) bool
    """
    from scipy.spatial import cKDTree

    from .completion import neighbour_planes

    pts = np.asarray(points, np.float64)
    k = min(k, len(pts) - 1)
    if k < 3:
        return np.ones(len(pts), bool)
    dist, idx = cKDTree(pts).query(pts, k=k + 1)
    centroid, normal = neighbour_planes(pts, idx[:, 1:])  # without the point itself
    spacing = max(float(np.median(dist[:, 1])), 1e-12)
    height = np.abs(np.einsum("ni,ni->n", pts - centroid, normal)) / spacing
    med = float(np.median(height))
    mad = 1.4826 * float(np.median(np.abs(height - med)))
    return height <= med + max(STRAY_DEVIATIONS * mad, 1.0)


def belief_mesh(
    points: np.ndarray, normals: np.ndarray | None = None, resolution: int = MESH_RESOLUTION
):
    """A watertight, outward-oriented surface mesh through oriented ``points``.

    The implicit is, at each grid node, the distance along the normal to the tangent
    planes of the ``_MESH_K`` nearest points, averaged with weights falling off with
    distance (a smoothed signed distance); its zero level is meshed by marching cubes.
    The grid's outer layer is forced outside so the surface closes, and only the
    largest piece is kept (stray bits from sparse regions are not the object).

    Parameters
    ----------
    points : (n, 3) float64
        Surface points, m.
    normals : (n, 3) float64 or None
        Outward normals; estimated from ``points`` when None.
    resolution : int
        Grid cells along the longest side of the points' bounding box.

    Returns
    -------
    mesh : trimesh.Trimesh
        Watertight, with outward face normals (positive volume), m.

    Raises
    ------
    InputError
        Fewer than 4 points, or points with NaN.
    ExecutionError
        No closed surface could be built. An open belief (a patch, a bowl) is not an
        error: it gets a thin closed shell around it.
    """
    import mcubes
    import trimesh
    from scipy.spatial import cKDTree

    from .completion import estimate_normals

    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 4 or not np.isfinite(pts).all():
        raise InputError(f"a mesh needs at least 4 finite (n, 3) points, got {pts.shape}")
    nrm = estimate_normals(pts) if normals is None else np.asarray(normals, np.float64)
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    keep = not_stray(pts)
    pts, nrm = pts[keep], nrm[keep]
    lo, hi = pts.min(0), pts.max(0)
    step = float((hi - lo).max()) / max(int(resolution), 8)
    if step <= 0:
        raise InputError("a mesh needs points that span a volume; all points coincide")
    lo, hi = lo - 3 * step, hi + 3 * step
    axes = [np.arange(a, b + step / 2, step) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    tree = cKDTree(pts)
    dist, idx = tree.query(grid, k=min(_MESH_K, len(pts)), workers=-1)
    plane = np.einsum("gki,gki->gk", grid[:, None, :] - pts[idx], nrm[idx])
    # Weights fall off at the spacing of the points, so near the surface the nearest
    # planes decide; far from it they even out, and the sign is a vote of all k, so one
    # misoriented normal cannot flip a cone of space. Twice the spacing blurred a
    # generated belief's noisy layer of points into a rounder, shrunken surface: 14 % more
    # Chamfer to the true surface on the random_urdfs, 0.1 mm farther from the contacts
    # (docs/completion.md, session 13).
    spacing = float(np.median(tree.query(pts, k=2)[0][:, 1]))
    w = np.exp(-((dist / max(spacing, step)) ** 2))
    w = np.where(w.sum(1, keepdims=True) > 1e-9, w, 1.0)
    sdf = (w * plane).sum(1) / w.sum(1)
    vol = sdf.reshape([len(a) for a in axes])
    edge = 2 * step  # the grid's skin is outside: the surface cannot run off the grid
    vol[[0, -1]] = vol[:, [0, -1]] = vol[:, :, [0, -1]] = edge
    # A node exactly on the surface (a flat face on a grid plane) gives triangles of zero
    # area, which trimesh drops, opening holes; nudged outside it gives none. The nudge
    # keeps the vertices around such a node apart by more than float32 resolves at a
    # metre (PLY stores float32: closer ones merge on reading and pinch the surface).
    vol[np.abs(vol) < 1e-3 * step] = 1e-3 * step
    verts, faces = mcubes.marching_cubes(vol, 0.0)
    if not len(faces):
        raise ExecutionError("no surface found: the points bound no volume")
    mesh = trimesh.Trimesh(verts * step + lo, faces, process=True)
    parts = mesh.split(only_watertight=True)
    if not len(parts):
        raise ExecutionError("the belief surface did not close into a watertight mesh")
    mesh = max(parts, key=lambda m: abs(m.volume))
    if mesh.volume < 0:  # marching cubes winds faces inward for an inside-negative field
        mesh.invert()
    return mesh


def write_mesh(path: str | Path, mesh) -> None:
    """``mesh`` as PLY (binary) or OBJ, by suffix, written atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: unsupported mesh format {suffix!r}; use .ply or .obj")
    data = mesh.export(file_type=suffix[1:])
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as f:
        f.write(data if isinstance(data, bytes) else data.encode("utf-8"))


def write_belief_mesh(out_dir: str | Path, belief: Belief, stem: str = "belief_mesh") -> list[Path]:
    """``belief_mesh.ply`` and ``belief_mesh.obj`` of ``belief`` in ``out_dir``; the paths."""
    mesh = belief_mesh(belief.points, belief_normals(belief))
    paths = [Path(out_dir) / f"{stem}{suffix}" for suffix in MESH_SUFFIXES]
    for path in paths:
        write_mesh(path, mesh)
    return paths
