"""Pieces the baseline completers share: a first guess of the object, surface sampling."""

from __future__ import annotations

import numpy as np

#: Mean squared sine of the normals' turn about a direction below which the normal
#: lines are not trusted to place the centre along it (about 10 degrees).
FLAT_SIN2 = 0.03


def centre_from_normals(
    points: np.ndarray, normals: np.ndarray, prior_radius: float = 0.03
) -> tuple[np.ndarray, float]:
    """A first guess of the object's centre and radius from contacts and their normals.

    The centre is the point closest (least squares) to every inward normal line. Along a
    direction in which the normals barely turn (a flat or one-sided patch) the lines are
    near parallel and their crossing is decided by the normals' noise, which put the
    centre of a 6 cm cube's face 6 cm behind it; there a prior takes over, the centre
    ``prior_radius`` behind the patch. The hand-over is smooth in how much the normals
    turn (their mean squared sine about the direction, :data:`FLAT_SIN2`).

    Parameters
    ----------
    points, normals : (n, 3) float64

    Returns
    -------
    centre : (3,) float64
    radius : float
        Mean distance from the centre to the contacts, m.
    """
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]  # (n, 3, 3) I - n n^T
    prior = points.mean(axis=0) - prior_radius * n.mean(axis=0)
    count = len(points)
    lam, V = np.linalg.eigh(proj.sum(axis=0))
    b = np.einsum("nij,nj->i", proj, points)
    # Per eigen-direction: a weak pull to the prior everywhere, a strong one where the
    # normal lines hold too little information to place the centre.
    w = count * (1e-2 + 10.0 * np.clip(FLAT_SIN2 - lam / count, 0.0, None))
    centre = V @ ((V.T @ b + w * (V.T @ prior)) / (lam + w))
    radius = float(np.linalg.norm(points - centre, axis=1).mean())
    # A centre in front of the contacts (normals point away from it) is a bad guess.
    if np.mean(np.sum((points - centre) * n, axis=1)) <= 0:
        centre, radius = prior, prior_radius
    return centre, max(radius, 5e-3)


def farthest_subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` points spread evenly (farthest-point sampling, random start)."""
    m = len(points)
    if m <= n:
        return np.concatenate([np.arange(m), rng.integers(0, m, n - m)])
    chosen = np.empty(n, np.int64)
    chosen[0] = rng.integers(m)
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for i in range(1, n):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[i]], axis=1))
    return chosen
