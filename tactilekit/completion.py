"""What every completer needs before it predicts: a checked cloud and its normals.

Completers share these checks so a bad cloud gets the same clear one-line
:class:`~tactilekit.errors.InputError` whichever model is behind ``--completer``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .errors import InputError
from .types import TactileCloud

MIN_POINTS = 3
#: Extents a tactile cloud of a graspable object can have, m.
MIN_EXTENT, MAX_EXTENT = 1e-3, 5.0


def estimate_normals(points: np.ndarray, k: int = 12) -> np.ndarray:
    """Unit normals by local PCA, oriented away from the cloud's centroid.

    Parameters
    ----------
    points : (n, 3) float64

    Returns
    -------
    normals : (n, 3) float64
    """
    n = len(points)
    k = int(min(max(k, 3), n))
    _, idx = cKDTree(points).query(points, k=k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    out = points - points.mean(axis=0)
    normals *= np.where(np.sum(normals * out, axis=1) < 0, -1.0, 1.0)[:, None]
    return normals


def prepare_cloud(cloud: TactileCloud) -> tuple[np.ndarray, np.ndarray]:
    """Checked, de-duplicated contact points and unit normals of ``cloud``.

    Duplicate contacts (one taxel read at several instants) are merged. Missing normals
    (zero or non-finite rows) are estimated from the cloud.

    Returns
    -------
    points : (m, 3) float64
    normals : (m, 3) float64

    Raises
    ------
    InputError
        Empty cloud, NaN or infinite coordinates, fewer than 3 distinct points, or an
        extent outside 1 mm .. 5 m (wrong units?).
    """
    if not isinstance(cloud, TactileCloud):
        raise InputError(f"a completer takes a TactileCloud, got {type(cloud).__name__}")
    if len(cloud) == 0:
        raise InputError("the tactile cloud is empty: nothing has been touched yet")
    pts = cloud.points
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts)).any(axis=1).sum())
        raise InputError(f"the tactile cloud has {bad} point(s) with NaN or infinite coordinates")
    # Merge contacts closer than 0.1 mm: the same taxel read at several instants.
    _, first = np.unique(np.round(pts / 1e-4).astype(np.int64), axis=0, return_index=True)
    first = np.sort(first)
    pts = pts[first]
    nrm = cloud.normals[first]
    if len(pts) < MIN_POINTS:
        raise InputError(
            f"the tactile cloud has {len(pts)} distinct point(s); a completion needs at least"
            f" {MIN_POINTS}"
        )
    extent = float(np.ptp(pts, axis=0).max())
    if not MIN_EXTENT <= extent <= MAX_EXTENT:
        raise InputError(
            f"the tactile cloud spans {extent:.3g} m; expected {MIN_EXTENT:g} .. {MAX_EXTENT:g} m"
            " (points must be in metres)"
        )
    length = np.linalg.norm(nrm, axis=1)
    missing = ~np.isfinite(length) | (length < 1e-6)
    if missing.any():
        est = estimate_normals(pts)
        nrm = np.where(missing[:, None], est, nrm)
        length = np.linalg.norm(nrm, axis=1)
    return pts, nrm / length[:, None]
