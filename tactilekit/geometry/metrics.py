"""Point-cloud metrics: nearest distances, Chamfer distance, F-score, contact volume.

All distances are Euclidean (L2, not squared) and in metres unless a function says
otherwise.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from tactilekit.errors import InputError
from tactilekit.geometry._checks import as_cloud
from tactilekit.geometry.normalize import Normalization, fit_normalization

__all__ = [
    "chamfer_distance",
    "contact_volume",
    "coverage_distance",
    "dense_chamfer",
    "fscore",
    "nearest_distances",
    "normalized_chamfer",
]

# below this many queries, the thread start-up of workers=-1 costs more than it saves
_PARALLEL_MIN = 20_000


def _workers(n: int) -> int:
    return -1 if n >= _PARALLEL_MIN else 1


def nearest_distances(points: ArrayLike, reference: ArrayLike) -> NDArray:
    """Distance from each point to its nearest neighbour in ``reference``.

    With the predicted shape as ``points`` and the measured contacts as ``reference``
    this is the coverage distance d_min of the exploration (how far each predicted
    point is from anything touched).

    Parameters
    ----------
    points : (n, 3) float64
    reference : (m, 3) float64

    Returns
    -------
    distances : (n,) float64
      Metres.
    """
    return _nearest(as_cloud(points, "points"), as_cloud(reference, "reference cloud"))


def _nearest(p: NDArray, r: NDArray) -> NDArray:
    """:func:`nearest_distances` of checked clouds."""
    d, _ = cKDTree(r).query(p, k=1, workers=_workers(len(p)))
    return d


def chamfer_distance(
    a: ArrayLike, b: ArrayLike, normalize_by: Normalization | ArrayLike | None = None
) -> float:
    """Symmetric Chamfer distance: the mean of the two mean nearest-neighbour distances.

    ``CD(A, B) = 0.5 * (mean_{a in A} min_{b in B} |a - b| + mean_{b in B} min_{a in A} |a - b|)``

    with ``|.|`` the Euclidean norm (not squared).

    Parameters
    ----------
    a : (n, 3) float64
    b : (m, 3) float64
      Metres.
    normalize_by : Normalization, (k, 3) float64 or None
      Divide the result by this normalisation's scale (a cloud is fitted with eq. 2,
      lambda = 1). None returns metres.

    Returns
    -------
    distance : float
      Metres, or unitless when normalised.
    """
    a = as_cloud(a, "first cloud")
    b = as_cloud(b, "second cloud")
    cd = 0.5 * (float(_nearest(a, b).mean()) + float(_nearest(b, a).mean()))
    if normalize_by is None:
        return cd
    norm = (
        normalize_by if isinstance(normalize_by, Normalization) else fit_normalization(normalize_by)
    )
    return cd / norm.scale


def normalized_chamfer(pred: ArrayLike, gt: ArrayLike, by: Normalization | None = None) -> float:
    """Chamfer distance divided by the object's size (unitless).

    Parameters
    ----------
    pred : (n, 3) float64
    gt : (m, 3) float64
      Metres.
    by : Normalization or None
      Divide by this normalisation's scale instead (e.g. the input cloud's eq. 2 scale,
      to measure in the completion model's frame). By default the divisor is the
      diagonal of the ground truth's bounding box: stable for every shape, where the
      ground truth's own eq. 2 scale is close to zero for a complete sphere.

    Returns
    -------
    distance : float
    """
    if by is not None:
        return chamfer_distance(pred, gt, normalize_by=by)
    g = as_cloud(gt, "gt")
    size = _diagonal(g)
    return chamfer_distance(pred, g) / size


def _diagonal(gt: NDArray) -> float:
    """The bounding-box diagonal of a checked ground-truth cloud, metres; InputError at 0."""
    size = float(np.linalg.norm(gt.max(axis=0) - gt.min(axis=0)))
    if size <= 0:
        raise InputError("the ground truth has zero size")
    return size


#: Fewest ground-truth points of :func:`dense_chamfer`: with fewer, the ground truth's own
#: sampling spacing is a visible part of the distance.
DENSE_MIN_POINTS = 10_000


def dense_chamfer(
    pred: ArrayLike, gt_dense: ArrayLike, cloud: ArrayLike | None = None
) -> dict[str, float]:
    """Chamfer distance of a belief to a dense ground-truth sample, three ways.

    Parameters
    ----------
    pred : (n, 3) float64
      The belief, metres.
    gt_dense : (m, 3) float64
      The ground-truth surface sampled with m >= 10 000 points, metres.
    cloud : (k, 3) float64 or None
      The tactile cloud the belief was completed from: its eq. 2 scale (lambda = 1)
      gives the distance in the completion model's normalised frame, the frame of the
      paper's normalised Chamfer (eqs. 1-2). None, or a cloud too small or degenerate
      to fit, leaves that figure out.

    Returns
    -------
    figures : dict
      ``chamfer_dense_mm`` (millimetres), ``chamfer_dense_norm`` (divided by the ground
      truth's bounding-box diagonal) and, with ``cloud``, ``chamfer_model_frame``.
    """
    g = as_cloud(gt_dense, "dense ground truth")
    if len(g) < DENSE_MIN_POINTS:
        raise InputError(
            f"a dense Chamfer distance needs >= {DENSE_MIN_POINTS} ground-truth points,"
            f" got {len(g)}"
        )
    cd = chamfer_distance(pred, g)
    out = {"chamfer_dense_mm": 1000.0 * cd, "chamfer_dense_norm": cd / _diagonal(g)}
    if cloud is not None:
        try:
            out["chamfer_model_frame"] = cd / fit_normalization(cloud).scale
        except InputError:
            pass  # too few or coincident contacts: no frame to measure in
    return out


def fscore(pred: ArrayLike, gt: ArrayLike, threshold: float) -> tuple[float, float, float]:
    """F-score at a distance threshold.

    precision = fraction of ``pred`` within ``threshold`` of ``gt``;
    recall = fraction of ``gt`` within ``threshold`` of ``pred``;
    f = 2 precision recall / (precision + recall), 0 when both are 0.

    Parameters
    ----------
    pred : (n, 3) float64
    gt : (m, 3) float64
      Metres.
    threshold : float
      Metres, > 0 (a point exactly at the threshold counts).

    Returns
    -------
    f, precision, recall : float
    """
    if not (np.isfinite(threshold) and threshold > 0):
        raise InputError(f"F-score threshold must be a positive distance, got {threshold!r}")
    p = as_cloud(pred, "predicted cloud")
    g = as_cloud(gt, "ground-truth cloud")
    precision = float((_nearest(p, g) <= threshold).mean())
    recall = float((_nearest(g, p) <= threshold).mean())
    total = precision + recall
    f = 0.0 if total == 0 else 2 * precision * recall / total
    return f, precision, recall


def contact_volume(points: ArrayLike, voxel: float = 1e-3) -> float:
    """Volume of the voxels (of side ``voxel``) that hold at least one point.

    The grid is anchored at the world origin: voxel ``i`` along an axis spans
    ``[i * voxel, (i + 1) * voxel)``. The paper voxelises the accumulated tactile cloud
    at 1 mm and reports mm^3; this returns m^3 (multiply by 1e9 for mm^3).

    Parameters
    ----------
    points : (n, 3) float64
      Metres; an empty cloud (an interaction that touched nothing) has volume 0.
    voxel : float
      Voxel side, metres.

    Returns
    -------
    volume : float
      Cubic metres.
    """
    if not (np.isfinite(voxel) and voxel > 0):
        raise InputError(f"voxel size must be a positive length, got {voxel!r}")
    p = as_cloud(points, "contact cloud", allow_empty=True)
    if len(p) == 0:
        return 0.0
    idx = np.floor(p / voxel).astype(np.int64)
    occupied = len(np.unique(idx, axis=0))
    return float(occupied) * voxel**3


def coverage_distance(pred: ArrayLike, measured: ArrayLike) -> NDArray:
    """Deprecated alias of :func:`nearest_distances` (``nearest_distances(pred, measured)``).

    .. deprecated:: 0.2
       It was the same function under another name; it goes in the next release.
    """
    warnings.warn(
        "tactilekit.geometry.coverage_distance is deprecated: use"
        " nearest_distances(pred, measured), the same distances",
        DeprecationWarning,
        stacklevel=2,
    )
    return nearest_distances(pred, measured)
