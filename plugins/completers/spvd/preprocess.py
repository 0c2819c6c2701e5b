"""Input checks, normal estimation and the paper's per-sample normalisation (numpy only).

Shared by the completer (inference) and the training loop, so both see exactly the same
preprocessing.
"""

from __future__ import annotations

import numpy as np

from tactilekit.errors import InputError
from tactilekit.types import TactileCloud

#: Clouds spanning more than this (bounding-box diagonal, m) are refused: not metres?
MAX_EXTENT = 5.0
#: Clouds spanning less than this are refused: nothing to complete from.
MIN_EXTENT = 1e-3


def check_cloud(cloud: TactileCloud) -> tuple[np.ndarray, np.ndarray]:
    """Validate a tactile cloud and return its points and unit normals.

    Normals that are missing (zero rows, e.g. all zero when a source has none) are
    estimated from the points by local PCA, oriented away from the centroid.

    Parameters
    ----------
    cloud : TactileCloud

    Returns
    -------
    points : (m, 3) float64
    normals : (m, 3) float64, unit length

    Raises
    ------
    InputError
        Empty, a single contact, NaN or infinite values, all contacts at one point, or
        a bounding box over 5 m or under 1 mm across.
    """
    if not isinstance(cloud, TactileCloud):
        raise InputError(f"expected a TactileCloud, got {type(cloud).__name__}")
    pts = np.asarray(cloud.points, np.float64)
    nrm = np.asarray(cloud.normals, np.float64)
    n = len(pts)
    if n == 0:
        raise InputError("the tactile cloud is empty: shape completion needs contacts")
    if n == 1:
        raise InputError("the tactile cloud has a single contact: need at least 2")
    bad = int((~np.isfinite(pts)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} point(s) with NaN or infinite coordinates")
    bad = int((~np.isfinite(nrm)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} normal(s) with NaN or infinite values")
    extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    if extent == 0.0:
        raise InputError(f"all {n} contacts are at the same point: nothing to complete from")
    if extent > MAX_EXTENT:
        raise InputError(
            f"the tactile cloud spans {extent:.3g} m (over {MAX_EXTENT:g} m): not in metres?"
        )
    if extent < MIN_EXTENT:
        raise InputError(
            f"the tactile cloud spans {extent * 1e3:.3g} mm (under 1 mm): too small to complete"
        )
    length = np.linalg.norm(nrm, axis=1)
    missing = length < 1e-6
    out = np.empty_like(nrm)
    out[~missing] = nrm[~missing] / length[~missing, None]
    if missing.any():
        out[missing] = estimate_normals(pts)[missing]
    return pts, out


def estimate_normals(points: np.ndarray, k: int = 12) -> np.ndarray:
    """Unit normals by PCA of each point's ``k`` nearest neighbours, oriented outward.

    The normal is the eigenvector of the smallest eigenvalue of the local covariance,
    with its sign chosen to point away from the cloud's centroid. Degenerate
    neighbourhoods (collinear points, a point whose normal is perpendicular to the
    direction to the centroid) still get a valid unit vector, without warnings.

    Parameters
    ----------
    points : (n, 3) float64, n >= 2
    k : int
        Neighbourhood size (capped at n).

    Returns
    -------
    normals : (n, 3) float64
    """
    from scipy.spatial import cKDTree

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
    out = pts - pts.mean(axis=0)
    sign = np.sign(np.einsum("ni,ni->n", normals, out))
    sign[sign == 0] = 1.0
    return normals * sign[:, None]


#: The two scale definitions a checkpoint may name (its ``normalization.scale``).
SCALES = ("rms-norm", "std-norm")


def normalization(
    points: np.ndarray, lam: float, scale: str = "rms-norm"
) -> tuple[np.ndarray, float]:
    """Per-sample normalisation (the paper's eq. 1-2) fitted to the measured cloud.

    ``P'' = (P - mean) / (lam * sigma)``. With ``scale="std-norm"``, ``sigma`` is the
    paper's literal ``std(|P'|)`` (population std of the centred points' norms, from
    :func:`tactilekit.geometry.fit_normalization`). With ``"rms-norm"`` (the default)
    it is ``sqrt(mean |P'|^2)``, the RMS of the norms. The literal form is the spread
    of the norms about *their* mean: it goes to zero for contacts all around a ball
    (every norm is the radius), so a well-covered ball would be blown up by a large,
    noisy factor exactly when exploration is going well; the RMS form never degenerates
    for distinct points and is SPVD's scalar-std normalisation up to sqrt(3). On the
    synthetic training distribution the ratio of the target's RMS radius to sigma has
    p1-p99 0.96-3.7 with rms-norm and 3.2-15.7 with std-norm.

    Parameters
    ----------
    points : (m, 3) float64
        The measured contacts.
    lam : float
        lambda: larger values shrink the normalised cloud.
    scale : {"rms-norm", "std-norm"}

    Returns
    -------
    mean : (3,) float64
    scale : float
        ``lam * sigma``; normalised = (P - mean) / scale, world = normalised * scale + mean.
    """
    pts = np.asarray(points, np.float64)
    if scale == "std-norm":
        from tactilekit.geometry import fit_normalization

        fitted = fit_normalization(pts, lam)
        return np.array(fitted.center), float(fitted.scale)
    if scale != "rms-norm":
        raise InputError(f"unknown normalisation scale {scale!r}; use one of {SCALES}")
    mean = pts.mean(axis=0)
    sigma = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    if not sigma > 0.0:
        raise InputError("cannot normalise a cloud whose points are all identical")
    return mean, lam * sigma
