"""Per-sample normalisation of point clouds (the paper's eqs. 1-2).

    P'  = P - mean(P)                         (1)
    P'' = P' / (lambda * std(||P'||_2))       (2)

``std`` is the population standard deviation (``ddof=0``) of the points' distances to
their centroid. Normals are direction vectors and are unchanged by it.

Note that eq. 2 is ill-conditioned for clouds whose points are all nearly equidistant
from their centroid: a complete sphere has ``std(||P'||)`` close to 0, so its scale is
tiny and noisy. Partial tactile clouds, which the model normalises, are not like that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactilekit.errors import InputError
from tactilekit.geometry._checks import as_cloud

__all__ = ["Normalization", "fit_normalization", "normalize"]


@dataclass(frozen=True, eq=False)
class Normalization:
    """A fitted normalisation: ``apply(p) = (p - center) / scale``.

    Attributes
    ----------
    center : (3,) float64
      The cloud's mean, metres.
    scale : float
      ``lam * std(||P - center||)``, metres.
    """

    center: NDArray
    scale: float

    def __post_init__(self) -> None:
        center = np.array(self.center, dtype=np.float64).reshape(3)
        center.flags.writeable = False
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "scale", float(self.scale))
        if not (np.isfinite(center).all() and np.isfinite(self.scale) and self.scale > 0):
            raise InputError(f"invalid normalisation: center {center}, scale {self.scale}")

    def apply(self, points: ArrayLike) -> NDArray:
        """``points : (n, 3) float64`` metres -> normalised ``(n, 3) float64``."""
        return (np.asarray(points, dtype=np.float64) - self.center) / self.scale

    def invert(self, points: ArrayLike) -> NDArray:
        """Normalised ``points : (n, 3) float64`` -> metres ``(n, 3) float64``."""
        return np.asarray(points, dtype=np.float64) * self.scale + self.center

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly form (``center`` as a list)."""
        return {"center": [float(c) for c in self.center], "scale": float(self.scale)}


def fit_normalization(points: ArrayLike, lam: float = 1.0) -> Normalization:
    """Fit eqs. 1-2 to a cloud.

    Parameters
    ----------
    points : (n, 3) float64
      At least two distinct points, metres.
    lam : float
      The paper's lambda (> 0).

    Raises
    ------
    InputError
      Empty cloud, NaN/inf coordinates, a single point, or all points at the same
      distance from the centroid (std 0: identical points, or e.g. the vertices of a
      regular polyhedron).
    """
    if not (np.isfinite(lam) and lam > 0):
        raise InputError(f"normalisation lambda must be positive, got {lam!r}")
    p = as_cloud(points, "cloud to normalise")
    if len(p) < 2:
        raise InputError("cannot normalise a single point (the spread is zero)")
    if np.ptp(p, axis=0).max() == 0.0:
        raise InputError("cannot normalise: all points are identical (the spread is zero)")
    center = p.mean(axis=0)
    radii = np.linalg.norm(p - center, axis=1)
    spread = float(radii.std())
    # relative test: rounding leaves a spread of ~1e-16 * radius for equidistant points
    if spread <= 1e-9 * float(radii.max()):
        raise InputError(
            "cannot normalise: all points are equally far from their centroid "
            "(std of the distances is zero)"
        )
    return Normalization(center=center, scale=float(lam) * spread)


def normalize(points: ArrayLike, lam: float = 1.0) -> tuple[NDArray, Normalization]:
    """Normalise a cloud per eqs. 1-2.

    Parameters
    ----------
    points : (n, 3) float64
      Metres.
    lam : float
      The paper's lambda.

    Returns
    -------
    normalized : (n, 3) float64
    normalization : Normalization
      ``normalization.invert(normalized)`` gives ``points`` back.
    """
    norm = fit_normalization(points, lam)
    return norm.apply(points), norm
