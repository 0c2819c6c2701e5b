"""Pieces the baseline completers share: a first guess of the object, surface sampling."""

from __future__ import annotations

import numpy as np


def centre_from_normals(
    points: np.ndarray, normals: np.ndarray, prior_radius: float = 0.03
) -> tuple[np.ndarray, float]:
    """A first guess of the object's centre and radius from contacts and their normals.

    The centre is the point closest (least squares) to every inward normal line; on a
    flat patch the lines are parallel and the problem degenerate, so a weak prior pulls
    the centre to ``prior_radius`` behind the patch.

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
    w = 1e-2 * len(points)
    A = proj.sum(axis=0) + w * np.eye(3)
    b = np.einsum("nij,nj->i", proj, points) + w * prior
    centre = np.linalg.solve(A, b)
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
