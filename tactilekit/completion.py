"""What every completer needs around its prediction: a checked cloud, counts, an rng,
and a check of the output.

:meth:`tactilekit.interfaces.Completer.complete` runs these for every completer, so a
bad cloud gets the same clear one-line :class:`~tactilekit.errors.InputError` whichever
model is behind ``--completer``, and a broken completer's output a
:class:`~tactilekit.errors.PluginError` naming it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .errors import InputError, PluginError
from .types import Belief, TactileCloud

MIN_POINTS = 3
#: Contacts closer than this are one contact read twice, m (0.1 mm).
MERGE_RADIUS = 1e-4
#: The seed of the generator :meth:`Completer.complete` makes when given none.
DEFAULT_SEED = 0
#: Extents a tactile cloud of a graspable object can have, m.
MIN_EXTENT, MAX_EXTENT = 1e-3, 5.0


def neighbour_planes(points: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares plane through each row of neighbours ``points[idx]``.

    Parameters
    ----------
    points : (n, 3) float64
    idx : (m, k) int
        Each plane's neighbours, as indices into ``points``.

    Returns
    -------
    centroid : (m, 3) float64
        Mean of each row's neighbours.
    normal : (m, 3) float64
        Unit normal of each plane (the smallest principal axis), unoriented.
    """
    nb = points[idx]  # (m, k, 3)
    centroid = nb.mean(axis=1)
    d = nb - centroid[:, None]
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))  # ascending eigenvalues
    return centroid, vecs[:, :, 0]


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
    _, normals = neighbour_planes(pts, np.asarray(idx).reshape(n, k))
    sign = np.sign(np.einsum("ni,ni->n", normals, pts - pts.mean(axis=0)))
    sign[sign == 0] = 1.0
    return normals * sign[:, None]


def checked_cloud(cloud: TactileCloud) -> TactileCloud:
    """``cloud`` checked, with merged duplicate contacts and unit normals.

    Contacts within :data:`MERGE_RADIUS` of an earlier one (the same place read at
    several instants or by two taxels) are merged, the first reading kept. Missing
    normals (zero rows, as from a file without normals) are estimated from the cloud.

    Raises
    ------
    InputError
        Not a TactileCloud, an empty cloud, NaN or infinite points or normals, fewer
        than 3 distinct points, or a bounding box outside 1 mm .. 5 m across (wrong
        units?).
    """
    if not isinstance(cloud, TactileCloud):
        raise InputError(f"a completer takes a TactileCloud, got {type(cloud).__name__}")
    n = len(cloud)
    if n == 0:
        raise InputError("the tactile cloud is empty: nothing has been touched yet")
    bad = int((~np.isfinite(cloud.points)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} point(s) with NaN or infinite coordinates")
    bad = int((~np.isfinite(cloud.normals)).any(axis=1).sum())
    if bad:
        raise InputError(f"the tactile cloud has {bad} normal(s) with NaN or infinite values")
    merged = cloud.merge(MERGE_RADIUS)
    pts, nrm = merged.points, merged.normals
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
    merged.normals = nrm / length[:, None]
    return merged


def prepare_cloud(cloud: TactileCloud) -> tuple[np.ndarray, np.ndarray]:
    """The points and unit normals of :func:`checked_cloud` (same checks and errors).

    Returns
    -------
    points : (m, 3) float64
    normals : (m, 3) float64
    """
    checked = checked_cloud(cloud)
    return checked.points, checked.normals


def check_count(value: Any, name: str, most: int) -> int:
    """``value`` as an int in 1..``most``, else an :class:`~tactilekit.errors.InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if not 1 <= int(value) <= most:
        raise InputError(f"{name} must be in 1..{most}, got {value}")
    return int(value)


def make_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    """A generator from a Generator (used as is), an int seed, or None (seed 0)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng(DEFAULT_SEED)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise InputError(f"rng must be a numpy Generator, an int seed or None, got {rng!r}")


def check_belief(belief: Any, completer: str, n_points: int, n_samples: int) -> Belief:
    """Refuse a completer's output that is not what :meth:`Completer.complete` promises.

    Raises
    ------
    PluginError
        Not a Belief, other than ``n_points`` points (or ``n_samples`` samples), or
        non-finite values: a bug of the completer, not of the input.
    """
    label = f"completer {completer!r}"
    if not isinstance(belief, Belief):
        raise PluginError(f"{label} returned {type(belief).__name__}, not a Belief")
    if belief.points.shape != (n_points, 3):
        raise PluginError(
            f"{label} returned {belief.points.shape[0]} points, {n_points} were asked for"
        )
    want = (n_samples, n_points, 3)
    if n_samples > 1 and (belief.samples is None or belief.samples.shape != want):
        got = None if belief.samples is None else belief.samples.shape
        raise PluginError(f"{label} returned samples of shape {got}, expected {want}")
    for field_name in ("points", "normals", "samples", "variance"):
        value = getattr(belief, field_name)
        if value is not None and not np.isfinite(value).all():
            bad = int((~np.isfinite(value)).reshape(len(value), -1).any(axis=1).sum())
            raise PluginError(
                f"{label} returned NaN or infinite values in {bad} of {len(value)} {field_name}"
            )
    return belief
