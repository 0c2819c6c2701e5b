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
    """Unit normals by PCA of each point's ``k`` nearest neighbours, oriented outward.

    The normal is the eigenvector of the smallest eigenvalue of the local covariance,
    its sign chosen to point away from the cloud's centroid. Degenerate neighbourhoods
    (collinear points, a normal perpendicular to the direction to the centroid) still
    get a valid unit vector.

    Parameters
    ----------
    points : (n, 3) float64
    k : int
        Neighbourhood size (capped at n).

    Returns
    -------
    normals : (n, 3) float64
    """
    pts = np.asarray(points, np.float64)
    n = len(pts)
    if n == 0:
        return np.zeros((0, 3))
    k = int(min(max(k, 3), n))
    _, idx = cKDTree(pts).query(pts, k=k)
    idx = np.asarray(idx).reshape(n, k)
    nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)  # (n, k, 3)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    normals = vecs[:, :, 0]
    sign = np.sign(np.einsum("ni,ni->n", normals, pts - pts.mean(axis=0)))
    sign[sign == 0] = 1.0
    return normals * sign[:, None]


def prepare_cloud(cloud: TactileCloud) -> tuple[np.ndarray, np.ndarray]:
    """Checked, de-duplicated contact points and unit normals of ``cloud``.

    Duplicate contacts (one taxel read at several instants) are merged. Missing normals
    (zero rows, as from a file without normals) are estimated from the cloud.

    Returns
    -------
    points : (m, 3) float64
    normals : (m, 3) float64

    Raises
    ------
    InputError
        Empty cloud, NaN or infinite points or normals, fewer than 3 distinct points,
        or a bounding box outside 1 mm .. 5 m across (wrong units?).
    """
    if not isinstance(cloud, TactileCloud):
        raise InputError(f"a completer takes a TactileCloud, got {type(cloud).__name__}")
    n = len(cloud)
    if n == 0:
        raise InputError("the tactile cloud is empty: nothing has been touched yet")
    pts, nrm = cloud.points, cloud.normals
    bad = int((~np.isfinite(pts)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} point(s) with NaN or infinite coordinates")
    bad = int((~np.isfinite(nrm)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} normal(s) with NaN or infinite values")
    # Merge contacts closer than 0.1 mm: the same taxel read at several instants.
    _, first = np.unique(np.round(pts / 1e-4).astype(np.int64), axis=0, return_index=True)
    first = np.sort(first)
    pts, nrm = pts[first], nrm[first]
    m = len(pts)
    if n == 1:
        raise InputError(
            f"the tactile cloud has a single contact; a completion needs at least {MIN_POINTS}"
            " distinct points"
        )
    if m == 1:
        raise InputError(
            f"all {n} contacts are at the same point (1 distinct point); a completion needs"
            f" at least {MIN_POINTS}"
        )
    if m < MIN_POINTS:
        raise InputError(
            f"the tactile cloud has {m} distinct points; a completion needs at least {MIN_POINTS}"
        )
    extent = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    expected = f"expected {MIN_EXTENT:g} .. {MAX_EXTENT:g} m across"
    if extent > MAX_EXTENT:
        raise InputError(
            f"the tactile cloud spans {extent:.3g} m: {expected} (points must be in metres)"
        )
    if extent < MIN_EXTENT:
        raise InputError(f"the tactile cloud spans {extent * 1e3:.3g} mm (under 1 mm): {expected}")
    length = np.linalg.norm(nrm, axis=1)
    missing = length < 1e-6
    if missing.any():
        nrm = np.where(missing[:, None], estimate_normals(pts), nrm)
        length = np.linalg.norm(nrm, axis=1)
    return pts, nrm / length[:, None]
