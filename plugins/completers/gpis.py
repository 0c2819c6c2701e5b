"""The ``gpis`` baseline: a Gaussian-process implicit surface, the classic of active touch.

The surface is the zero level set of a GP over the signed distance: contacts are
observations f = 0, points a few mm along each normal are f = +d (outside) and f = -d
(inside). The prior mean is a sphere around the centre the normals point away from,
so far from any contact the surface closes like a ball instead of vanishing. Output
points are found by Newton steps from the prior sphere onto the posterior mean's zero
level; their posterior variance is the belief's ``variance``, and samples displace
them along the normal by that standard deviation.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from tactilekit import hookimpl
from tactilekit.interfaces import Completer
from tactilekit.types import Belief, TactileCloud

from ._common import centre_from_normals, farthest_subsample


class GPIS:
    """A fitted GP implicit surface with a squared-exponential kernel.

    Parameters
    ----------
    x : (m, 3) float64
        Training inputs, m.
    f : (m,) float64
        Signed-distance observations, m.
    centre, radius
        The spherical prior mean ``|x - centre| - radius``.
    length : float
        Kernel length scale, m.
    sigma_f, sigma_n : float
        Prior standard deviation and observation noise, m.
    """

    def __init__(self, x, f, centre, radius, length, sigma_f, sigma_n):
        self.x, self.centre, self.radius = x, centre, radius
        self.length, self.sf2 = length, sigma_f**2
        K = self._k(x, x) + sigma_n**2 * np.eye(len(x))
        self.chol = cho_factor(K, lower=True)
        self.alpha = cho_solve(self.chol, f - self._prior(x))

    def _prior(self, q: np.ndarray) -> np.ndarray:
        return np.linalg.norm(q - self.centre, axis=1) - self.radius

    def _k(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d2 = np.sum(a**2, 1)[:, None] + np.sum(b**2, 1)[None] - 2 * a @ b.T
        return self.sf2 * np.exp(-0.5 * np.maximum(d2, 0) / self.length**2)

    def mean_and_grad(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (k,) and its gradient (k, 3) at ``q`` (k, 3)."""
        ka = self._k(q, self.x) * self.alpha  # (k, m)
        rel = q - self.centre
        r = np.linalg.norm(rel, axis=1, keepdims=True).clip(1e-9)
        s = ka.sum(axis=1)
        mean = r[:, 0] - self.radius + s
        # d/dq sum_m k(q, x_m) alpha_m = -sum_m k alpha (q - x_m) / l^2, without (k, m, 3)
        grad = rel / r - (q * s[:, None] - ka @ self.x) / self.length**2
        return mean, grad

    def variance(self, q: np.ndarray) -> np.ndarray:
        k = self._k(q, self.x)
        v = cho_solve(self.chol, k.T)
        return np.maximum(self.sf2 - np.sum(k * v.T, axis=1), 0.0)


class GPISCompleter(Completer):
    """Gaussian-process implicit surface with a spherical prior; gives a variance.

    Parameters
    ----------
    offset : float
        Distance of the inside/outside observations along each normal, m.
    max_contacts : int
        Contacts kept (farthest-point subsampled) to bound the O(m^3) fit.
    """

    name = "gpis"

    def __init__(self, offset: float = 0.004, max_contacts: int = 300):
        self.offset = offset
        self.max_contacts = max_contacts

    def fit(self, points: np.ndarray, normals: np.ndarray, rng: np.random.Generator) -> GPIS:
        if len(points) > self.max_contacts:
            keep = farthest_subsample(points, self.max_contacts, rng)
            points, normals = points[keep], normals[keep]
        centre, radius = centre_from_normals(points, normals)
        d = self.offset
        x = np.vstack([points, points + d * normals, points - d * normals])
        f = np.r_[np.zeros(len(points)), np.full(len(points), d), np.full(len(points), -d)]
        return GPIS(x, f, centre, radius, length=0.5 * radius, sigma_f=0.3 * radius, sigma_n=5e-4)

    def _predict(
        self, cloud: TactileCloud, n_points: int, n_samples: int, rng: np.random.Generator
    ) -> Belief:
        gp = self.fit(cloud.points, cloud.normals, rng)
        u = rng.normal(size=(3 * n_points, 3))
        q = gp.centre + gp.radius * u / np.linalg.norm(u, axis=1, keepdims=True)
        for _ in range(12):  # Newton steps onto the zero level of the posterior mean
            f, g = gp.mean_and_grad(q)
            q = q - (f / np.maximum(np.sum(g * g, axis=1), 1e-9))[:, None] * g
        f, g = gp.mean_and_grad(q)
        ok = np.abs(f) < 1e-3
        q, g = (q[ok], g[ok]) if ok.sum() >= n_points // 4 else (q, g)
        pick = farthest_subsample(q, n_points, rng)
        points = q[pick]
        normals = g[pick] / np.linalg.norm(g[pick], axis=1, keepdims=True).clip(1e-12)
        var = gp.variance(points)
        samples = None
        if n_samples > 1:
            z = rng.normal(size=(n_samples, n_points, 1))
            z[0] = 0.0
            samples = points[None] + z * np.sqrt(var)[None, :, None] * normals[None]
        info = {"radius_m": gp.radius, "converged_fraction": float(ok.mean())}
        return Belief(points, normals, samples, var, info)


@hookimpl
def tactilekit_register_completers(register):
    register(
        "gpis",
        GPISCompleter,
        "Baseline: Gaussian-process implicit surface with a spherical prior (gives variance)",
    )
