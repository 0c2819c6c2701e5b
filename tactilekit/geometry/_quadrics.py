"""Closest points on ellipses and ellipsoids (axis-aligned, centred), vectorised.

The closest point ``p`` to ``y`` satisfies ``y_i = p_i (1 + t / a_i^2)`` for a scalar ``t``
(the Lagrange multiplier), so ``p_i = a_i^2 y_i / (t + a_i^2)`` and ``t`` is the root of

    F(t) = sum_i (a_i y_i / (t + a_i^2))^2 - 1.

With ``y`` folded into the first orthant, F is convex and strictly decreasing on
``t > -min(a)^2`` and its single root there gives the closest point for inside and outside
points alike (Eberly, "Distance from a point to an ellipse, an ellipsoid, or a
hyperellipsoid"). We solve for ``s = t + min(a)^2`` so the pole sits at ``s = 0`` with full
relative precision, start from the sphere-exact guess, and take safeguarded Newton steps
inside a bracket; points that have not converged after a few steps (near the pole: deep
inside, close to the longest axis) keep going alone, so the common case stays cheap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

_FAST_STEPS = 4
_TOL = 1e-12
_MAX_STEPS = 200


def closest_point(y: NDArray, radii: NDArray) -> tuple[NDArray, NDArray]:
    """Closest point on an axis-aligned ellipse/ellipsoid centred at the origin.

    Parameters
    ----------
    y : (d, n) float64
      Query points, one row per axis (d = 2 or 3), any signs.
    radii : (d,) float64
      Semi-axes, positive.

    Returns
    -------
    p : (d, n) float64
      Closest points on the surface, same signs as ``y``.
    signed : (n,) float64
      Signed distance, negative inside.
    """
    radii = np.asarray(radii, dtype=np.float64)
    a2 = radii**2
    amin2 = a2.min()
    shift = (a2 - amin2)[:, None]  # t + a_i^2 = s + shift_i
    sgn = np.where(y < 0, -1.0, 1.0)
    # a tiny floor keeps the point off the axis planes, where the root meets the pole
    ya = np.maximum(np.abs(np.ascontiguousarray(y)), 1e-12 * radii.max())
    ay = radii[:, None] * ya
    ay2 = ay * ay

    k2 = np.einsum("in,in->n", ya, ya / a2[:, None])  # (|y/a|)^2
    g2 = np.einsum("in,in->n", ya, ya / (a2 * a2)[:, None])  # |y/a^2|^2
    k = np.sqrt(k2)
    norm_y = np.sqrt(np.einsum("in,in->n", ya, ya))
    # bracket in s = t + amin^2: F(lo) >= 0 >= F(hi) (see module docstring). Written
    # without forming t, which would cancel catastrophically next to the pole (deep
    # inside, on the longest axis) and could put lo right of the root
    lo = np.maximum(np.max(ay - shift, axis=0), 0.0)
    hi = radii.max() * norm_y
    # exact for spheres: first-order distance (k-1)k/|y/a^2| turned into t
    s = (k - 1.0) * k2 / g2 + amin2
    s = np.clip(s, lo, hi)
    s = np.ascontiguousarray(s)

    s = _newton(s, lo, ay2, shift, _FAST_STEPS)
    resid = np.abs((ay2 / (s + shift) ** 2).sum(axis=0) - 1.0)
    bad = np.flatnonzero(resid > _TOL)
    if bad.size:
        sb, ay2b, lob = s[bad], ay2[:, bad], lo[bad]
        for _ in range(_MAX_STEPS // _FAST_STEPS):
            sb = _newton(sb, lob, ay2b, shift, _FAST_STEPS)
            rb = np.abs((ay2b / (sb + shift) ** 2).sum(axis=0) - 1.0)
            if (rb <= _TOL).all():
                break
        s[bad] = sb

    p = (a2[:, None] * ya) / (s + shift)
    # t > 0 outside, t < 0 inside; t itself is s - amin^2
    t = s - amin2
    diff = ya - p
    dist = np.sqrt(np.einsum("in,in->n", diff, diff))
    inside = k2 < 1.0
    signed = np.where(inside, -dist, dist)
    signed = np.where(np.abs(t) == 0.0, 0.0, signed)
    return p * sgn, signed


def _newton(s, lo, ay2, shift, steps):
    # F is convex and decreasing, so a Newton step never lands right of the root; one that
    # lands left of the bracket is pulled back to its left end, after which the iterates
    # climb monotonically to the root
    for _ in range(steps):
        den = s + shift
        q = ay2 / (den * den)
        f = q.sum(axis=0) - 1.0
        fp = (q / den).sum(axis=0)
        s = np.maximum(s + f / (2.0 * fp), lo)
    return s
