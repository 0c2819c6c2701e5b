"""Make a generated surface pass through the measured contacts, and measure how far it is.

The contacts are known points of the surface, but a diffusion sample only follows them
as a condition: its surface passes near them, not through them. :func:`pull_to_contacts`
closes that gap without copying a contact into the output: the generated points near the
contacts are projected onto the surface the contacts and their measured normals define,
then the belief's local surface at each contact (a plane fitted to its ``k`` nearest
generated points) is measured against the contact *along that plane's normal* and the
points move by a Gaussian-weighted average of those offsets. Points move across the
surface only (none is pulled onto a contact, the spacing of the samples is kept) and
the move fades out with distance from the contacts, so the unmeasured part of the shape
is left as the network drew it.

:func:`contact_distances` gives three measures of "contact to belief", because the
distance from a contact to its nearest belief point is biased by the points' spacing
(a surface through the contact sampled every 3 mm still has its nearest point ~1 mm away).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Generated points in each contact's local plane fit: enough to average out the
#: sampling noise of the points, few enough to stay local at 2048 points.
PLANE_K = 10
#: Nearest contacts averaged into one generated point's move: enough to average the
#: contacts' noise (a sensor gives 1-3 mm), few enough to stay within ~sigma.
PULL_K = 24


def local_planes(
    contacts: np.ndarray, points: np.ndarray, k: int = PLANE_K
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plane through the ``k`` generated points nearest each contact.

    Parameters
    ----------
    contacts : (m, 3) float64
    points : (n, 3) float64
        The generated surface points.
    k : int
        Points per fit (capped at n).

    Returns
    -------
    centroid : (m, 3) float64
        Mean of each contact's nearest points.
    normal : (m, 3) float64
        Unit normal of each fit (the smallest principal axis), unoriented.
    nearest : (m,) float64
        Distance from each contact to its nearest generated point.
    """
    k = int(min(max(k, 3), len(points)))
    dist, idx = cKDTree(points).query(contacts, k=k)
    nb = points[idx]  # (m, k, 3)
    centroid = nb.mean(axis=1)
    d = nb - centroid[:, None]
    return centroid, smallest_axes(d.transpose(0, 2, 1) @ d), dist[:, 0]


def smallest_axes(cov: np.ndarray) -> np.ndarray:
    """Unit eigenvectors of the smallest eigenvalue of symmetric 3 x 3 matrices.

    Closed form (the trigonometric eigenvalues of a symmetric 3 x 3, then the cross
    product of two rows of ``cov - lambda I``): 2-3x faster than ``numpy.linalg.eigh``
    on the thousands of small fits the pull makes per pass. A matrix whose smallest
    eigenvalue is not separated from the next (a line or a point of neighbours, where
    every cross product vanishes) falls back to ``eigh``.

    Parameters
    ----------
    cov : (m, 3, 3) float64
        Symmetric positive semi-definite.

    Returns
    -------
    axes : (m, 3) float64
        Unit vectors, sign arbitrary.
    """
    cov = np.asarray(cov, np.float64)
    eye = np.eye(3)
    q = np.trace(cov, axis1=1, axis2=2) / 3.0
    off = cov[:, 0, 1] ** 2 + cov[:, 0, 2] ** 2 + cov[:, 1, 2] ** 2
    p2 = ((np.diagonal(cov, axis1=1, axis2=2) - q[:, None]) ** 2).sum(1) + 2.0 * off
    p = np.sqrt(p2 / 6.0)
    b = (cov - q[:, None, None] * eye) / np.where(p > 0, p, 1.0)[:, None, None]
    phi = np.arccos(np.clip(np.linalg.det(b) / 2.0, -1.0, 1.0)) / 3.0
    lam = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)  # the smallest of the three
    r = cov - lam[:, None, None] * eye
    cross = np.stack(
        [np.cross(r[:, 0], r[:, 1]), np.cross(r[:, 0], r[:, 2]), np.cross(r[:, 1], r[:, 2])], 1
    )
    sq = np.einsum("mki,mki->mk", cross, cross)
    best = sq.argmax(axis=1)
    rows = np.arange(len(cov))
    v, vv = cross[rows, best], sq[rows, best]
    # The cross product scales with the squared gap to the other eigenvalues (p^4).
    bad = vv <= 1e-20 * np.maximum(p2, 1e-300) ** 2
    axes = v / np.sqrt(np.where(bad, 1.0, vv))[:, None]
    if bad.any():
        axes[bad] = np.linalg.eigh(cov[bad])[1][:, :, 0]
    return axes


def contact_offsets(contacts: np.ndarray, points: np.ndarray, k: int = PLANE_K) -> np.ndarray:
    """Each contact's offset from the belief's local plane, along its normal.

    Returns
    -------
    offsets : (m, 3) float64
        ``((c - centroid) . n) n``: what the local surface must move to contain ``c``.
    """
    centroid, normal, _ = local_planes(contacts, points, k)
    s = np.einsum("mi,mi->m", contacts - centroid, normal)
    return s[:, None] * normal


def pull_to_contacts(
    points: np.ndarray,
    contacts: np.ndarray,
    sigma: float,
    iterations: int = 2,
    k: int = PLANE_K,
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """Deform the generated surface smoothly so that it passes through the contacts.

    Two moves, both weighted over each generated point's :data:`PULL_K` nearest
    contacts with ``w_j = exp(-|p - c_j|^2 / (2 sigma^2))`` (normalised to sum 1) and
    faded by ``a(p) = exp(-d^2 / (2 sigma^2))``, ``d`` the distance to the nearest
    contact, so they reach a few ``sigma`` however dense the contacts are:

    1. with the measured ``normals``: ``p`` is projected onto the contacts' own
       surface, ``p -= a sum_j w_j ((p - c_j) . n_j) n``, ``n`` the weighted mean
       normal (this also flattens the generated points' noisy layer there);
    2. ``iterations`` times: the belief's offset at each contact (:func:`contact_offsets`,
       along the local plane's normal) is measured and ``p += a sum_j w_j o_j``: the
       belief's own local surface goes through the contacts, their noise averaged.

    Parameters
    ----------
    points : (n, 3) float64
        Generated points (any units; ``sigma`` in the same).
    contacts : (m, 3) float64
        Measured contact positions.
    sigma : float
        Falloff radius of a contact's pull, > 0.
    iterations : int
        Passes of step 2 (>= 1); the fit planes move with the points.
    k : int
        Points of each local plane fit.
    normals : (m, 3) float64, optional
        Unit contact normals; None (or all zero) skips step 1.

    Returns
    -------
    moved : (n, 3) float64
        New points; none is a copy of a contact (they move along normals only).
    """
    pts = np.array(points, np.float64)
    con = np.asarray(contacts, np.float64)
    if len(con) == 0 or len(pts) < 3:
        return pts
    kc = min(PULL_K, len(con))
    dist, idx = cKDTree(con).query(pts, k=kc)
    dist, idx = dist.reshape(len(pts), kc), idx.reshape(len(pts), kc)
    # Relative to the nearest contact's weight, so far points do not underflow to 0/0.
    # The weights are fixed from the first positions: the moves are a fraction of sigma,
    # and recomputing them would chase a moving target for no measurable gain.
    w = np.exp(-0.5 * (dist**2 - dist[:, :1] ** 2) / sigma**2)
    w /= w.sum(axis=1, keepdims=True)
    a = np.exp(-0.5 * (dist[:, 0] / sigma) ** 2)
    if normals is not None and np.any(normals):
        nrm = np.asarray(normals, np.float64)[idx]  # (n, kc, 3)
        n = np.einsum("nk,nki->ni", w, nrm)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        sd = np.einsum("nk,nk->n", w, np.einsum("nki,nki->nk", pts[:, None] - con[idx], nrm))
        pts -= (a * sd)[:, None] * n
    w *= a[:, None]
    for _ in range(max(1, int(iterations))):
        off = contact_offsets(con, pts, k)
        pts += np.einsum("nk,nki->ni", w, off[idx])
    return pts


def contact_distances(
    contacts: np.ndarray, points: np.ndarray, mesh=None, k: int = PLANE_K
) -> dict[str, np.ndarray]:
    """Distance from each contact to the belief, three ways.

    - ``"point"``: to the nearest belief point (biased upward by the points' spacing);
    - ``"plane"``: to the plane fitted to the ``k`` nearest belief points (unbiased
      where the belief covers the contact; it under-counts a contact beyond the
      belief's edge, which the ``"point"`` measure shows);
    - ``"mesh"``: to the closest point of ``mesh`` (a ``trimesh.Trimesh``, e.g.
      :func:`tactilekit.export.belief_mesh` of the belief), when one is given.

    Parameters
    ----------
    contacts : (m, 3) float64
    points : (n, 3) float64
    mesh : trimesh.Trimesh, optional

    Returns
    -------
    distances : dict of (m,) float64
        Same units as the inputs.
    """
    con = np.asarray(contacts, np.float64)
    pts = np.asarray(points, np.float64)
    centroid, normal, nearest = local_planes(con, pts, k)
    out = {
        "point": nearest,
        "plane": np.abs(np.einsum("mi,mi->m", con - centroid, normal)),
    }
    if mesh is not None:
        import trimesh

        _, d, _ = trimesh.proximity.closest_point(mesh, con)
        out["mesh"] = np.asarray(d, np.float64)
    return out
