"""Static pictures (PNG) of shapes and point clouds, drawn with matplotlib.

matplotlib is imported inside the functions, and only its object-oriented API with the
Agg canvas is used (no pyplot, no global backend switch), so importing tactilekit stays
fast and rendering works without a display and without touching a caller's pyplot state.

Coordinates are drawn in millimetres with equal scaling on all three axes.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactilekit.errors import InputError
from tactilekit.geometry._checks import as_cloud

if TYPE_CHECKING:
    import trimesh

    from tactilekit.geometry.shapes import Shape

__all__ = ["render_clouds", "render_shape"]

_MAX_FACES = 20_000  # beyond this, Poly3DCollection gets slow: draw surface samples instead
_MESH_COLOR = np.array([0.55, 0.65, 0.80])
_MESH_ALPHA = 0.85  # nearly opaque: shading reads better, clouds are drawn on top anyway


def render_shape(
    shape: Shape | trimesh.Trimesh,
    path: str | Path,
    points: ArrayLike | None = None,
    point_colors: Any = None,
    title: str | None = None,
    *,
    elev: float = 22.0,
    azim: float = -58.0,
    dpi: int = 120,
) -> Path:
    """Write a PNG of a shape's surface, optionally with a point cloud over it.

    Parameters
    ----------
    shape : Shape or trimesh.Trimesh
      What to draw (world frame).
    path : str or Path
      Output file; parent folders are created.
    points : (n, 3) float64 or None
      World-frame points in metres drawn over the surface (contacts, a prediction).
    point_colors : colour, (n,) float64, (n, 3) or (n, 4) float64, or None
      A matplotlib colour, one scalar per point (mapped with viridis), or RGB(A) rows.
    title : str or None
      Default: the shape's name.
    elev, azim : float
      View angles in degrees.
    dpi : int
      Resolution.

    Returns
    -------
    path : Path
      The file written.
    """
    clouds: dict[str, tuple[NDArray, Any]] = {}
    if points is not None:
        clouds["points"] = (np.asarray(points, dtype=np.float64), point_colors)
    if title is None:
        title = getattr(shape, "name", None) or "shape"
    return render_clouds(
        clouds, path, mesh=shape, title=title, legend=False, elev=elev, azim=azim, dpi=dpi
    )


def render_clouds(
    clouds: Mapping[str, tuple[ArrayLike, Any]],
    path: str | Path,
    mesh: Shape | trimesh.Trimesh | None = None,
    title: str | None = None,
    *,
    legend: bool = True,
    point_size: float = 4.0,
    elev: float = 22.0,
    azim: float = -58.0,
    dpi: int = 120,
) -> Path:
    """Write a PNG of labelled point clouds, optionally over a shape's surface.

    Parameters
    ----------
    clouds : mapping of label -> (points, color)
      ``points : (n, 3) float64`` in metres; ``color`` as for ``render_shape``'s
      ``point_colors`` (None picks the next colour of the cycle). E.g.
      ``{"belief": (pred, "tab:red"), "contacts": (tactile, "k")}``.
    path : str or Path
      Output file; parent folders are created.
    mesh : Shape, trimesh.Trimesh or None
      A surface to draw underneath (semi-transparent).
    title : str or None
    legend : bool
      Show a legend with the labels.
    point_size : float
      Marker area in points^2.

    Returns
    -------
    path : Path
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    layers = []
    for label, item in clouds.items():
        try:
            pts, color = item
        except (TypeError, ValueError):
            raise InputError(f"cloud {label!r} must be a (points, color) pair") from None
        p = as_cloud(pts, f"cloud {label!r}", allow_empty=True)
        layers.append((label, p * 1e3, color))

    fig = Figure(figsize=(6.4, 5.6), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    # mplot3d has no depth buffer: its per-collection depth sort would bury points under a
    # translucent surface; draw the surface first and the clouds over it, in given order
    ax.computed_zorder = False
    extent_pts = [p for _, p, _ in layers if len(p)]

    if mesh is not None:
        tm = mesh.to_mesh() if hasattr(mesh, "to_mesh") else mesh
        verts = np.asarray(tm.vertices) * 1e3
        faces = np.asarray(tm.faces)
        extent_pts.append(verts)
        if len(faces) <= _MAX_FACES:
            tri = verts[faces]
            normal = np.asarray(tm.face_normals)
            # a headlight raised a little: faces towards the camera are lit, silhouettes
            # and the underside darken
            e, a = np.deg2rad(elev), np.deg2rad(azim)
            view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
            light = view + np.array([0.0, 0.0, 0.35])
            light /= np.linalg.norm(light)
            shade = 0.3 + 0.7 * np.clip(normal @ light, 0.0, 1.0)
            colors = np.clip(_MESH_COLOR[None] * shade[:, None], 0, 1)
            rgba = np.concatenate([colors, np.full((len(colors), 1), _MESH_ALPHA)], axis=1)
            ax.add_collection3d(
                Poly3DCollection(tri, facecolors=rgba, edgecolors="none", linewidths=0, zorder=1)
            )
        else:
            rng = np.random.default_rng(0)
            samp = tm.sample(20_000, seed=rng) if hasattr(tm, "sample") else verts
            ax.scatter(*(np.asarray(samp) * 1e3).T, s=0.5, c=[_MESH_COLOR], alpha=0.4, zorder=1)

    for z, (label, p, color) in enumerate(layers, start=2):
        if len(p) == 0:
            continue
        kwargs: dict[str, Any] = {
            "s": point_size,
            "label": label,
            "depthshade": False,
            "zorder": z,
        }
        kwargs.update(_color_kwargs(label, color, len(p)))
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], **kwargs)

    _equal_axes(ax, extent_pts)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.view_init(elev=elev, azim=azim)
    if title:
        ax.set_title(title)
    if legend and layers:
        ax.legend(loc="upper left", fontsize=8, markerscale=3)

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, format="png")
    except OSError as exc:
        raise InputError(f"cannot write picture {path}: {exc.strerror or exc}") from None
    return path


def _color_kwargs(label: str, color: Any, n: int) -> dict[str, Any]:
    """scatter() arguments for a colour given as documented in ``render_shape``."""
    if color is None:
        return {}
    # a string or a tuple is one colour; an array holds one value or row per point
    if isinstance(color, (str, tuple)):
        return {"color": color}
    c = np.asarray(color, dtype=np.float64)
    if c.ndim == 1 and len(c) == n:
        return {"c": c, "cmap": "viridis"}
    if c.ndim == 2 and len(c) == n and c.shape[1] in (3, 4):
        return {"c": np.clip(c, 0, 1)}
    raise InputError(
        f"colours of cloud {label!r} must be one colour, (n,) values or (n, 3|4) rows "
        f"for its {n} points, got shape {c.shape}"
    )


def _equal_axes(ax: Any, arrays: list[NDArray]) -> None:
    if arrays:
        allp = np.concatenate(arrays)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
    else:
        lo, hi = -np.ones(3), np.ones(3)
    center = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2, 1e-3) * 1.05
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_box_aspect((1, 1, 1))
