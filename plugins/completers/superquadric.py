"""The ``superquadric`` baseline: one superquadric fitted to the contacts.

The classic primitive fit (Solina and Bajcsy): an 11-parameter superquadric (3 scales,
2 shape exponents, a rotation and a translation) fitted by least squares to the radial
distance of the contacts and to their normals, with weak priors towards an ellipsoid
and towards the centre the normals point away from. Several samples are bootstrap
refits, so their spread is the fit's own uncertainty.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from tactilekit import hookimpl
from tactilekit.interfaces import Completer
from tactilekit.types import Belief, TactileCloud

from ._common import centre_from_normals

E_MIN, E_MAX = 0.1, 1.9
A_MIN, A_MAX = 3e-3, 0.5
MAX_FIT_POINTS = 400


def _spow(x: np.ndarray, e: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** e


def _unpack(theta: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
    a = np.exp(theta[:3])
    return a, theta[3], theta[4], Rotation.from_rotvec(theta[5:8]).as_matrix(), theta[8:11]


def _inside_outside(
    local: np.ndarray, a: np.ndarray, e1: float, e2: float
) -> tuple[np.ndarray, np.ndarray]:
    """The inside-outside function F (n,) at ``local`` (n, 3), and its gradient (n, 3) in
    the local frame up to a positive factor per point (only its direction is used),
    computed from the same powers."""
    q = np.abs(local) / a + 1e-12
    xy = q[:, :2] ** (2 / e2)
    z = q[:, 2] ** (2 / e1)
    s = xy[:, 0] + xy[:, 1]
    F = (s ** (e2 / e1) + z).clip(1e-12)
    grad = np.empty_like(local)
    grad[:, :2] = (s.clip(1e-12) ** (e2 / e1 - 1.0))[:, None] * q[:, :2] ** (2 / e2 - 1.0) / a[:2]
    grad[:, 2] = q[:, 2] ** (2 / e1 - 1.0) / a[2]
    return F, grad * np.sign(local)


def _residuals(theta: np.ndarray, pts: np.ndarray, nrm: np.ndarray, r0: float) -> np.ndarray:
    a, e1, e2, R, t = _unpack(theta)
    local = (pts - t) @ R
    F, grad = _inside_outside(local, a, e1, e2)
    radial = np.linalg.norm(local, axis=1) * (1.0 - F ** (-e1 / 2))
    # Normal term: the inside-outside function's gradient against the contact normal.
    grad = grad @ R.T
    grad /= np.linalg.norm(grad, axis=1, keepdims=True) + 1e-300
    normal = 0.01 * (1.0 - np.sum(grad * nrm, axis=1))
    # Priors towards an ellipsoid of the first-guess radius: a one-sided patch leaves
    # the far extents unconstrained. Weighted by sqrt(n) so that a scale off by a factor
    # e costs as much as a 2 mm radial error at every contact.
    w = np.sqrt(len(pts))
    prior = [1e-3 * w * (e1 - 1.0), 1e-3 * w * (e2 - 1.0), *(2e-3 * w * np.log(a / r0))]
    return np.concatenate([radial, normal, np.asarray(prior)])


def fit_superquadric(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Least-squares superquadric parameters (11,) for contacts and normals (n, 3)."""
    centre, r0 = centre_from_normals(points, normals)
    theta0 = np.r_[np.log([r0] * 3), 1.0, 1.0, np.zeros(3), centre]
    lo = np.r_[np.log([A_MIN] * 3), E_MIN, E_MIN, -np.pi * np.ones(3), centre - 0.5]
    hi = np.r_[np.log([A_MAX] * 3), E_MAX, E_MAX, np.pi * np.ones(3), centre + 0.5]
    theta0 = np.clip(theta0, lo + 1e-9, hi - 1e-9)
    # Scaled by the Jacobian and stopped at a relative cost change of 1e-4: the fit's
    # valleys are long and flat (a one-sided patch), and the default tolerances ran
    # every such fit to its evaluation limit for changes far below the contacts' noise.
    res = least_squares(
        _residuals,
        theta0,
        bounds=(lo, hi),
        args=(points, normals, r0),
        max_nfev=200,
        x_scale="jac",
        ftol=1e-4,
        xtol=1e-4,
    )
    return res.x


def superquadric_surface(
    theta: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points (n, 3) and outward normals, spread by area over the fitted surface."""
    import trimesh

    a, e1, e2, R, t = _unpack(theta)
    eta, omega = np.meshgrid(np.linspace(-np.pi / 2, np.pi / 2, 33), np.linspace(-np.pi, np.pi, 65))
    x = a[0] * _spow(np.cos(eta), e1) * _spow(np.cos(omega), e2)
    y = a[1] * _spow(np.cos(eta), e1) * _spow(np.sin(omega), e2)
    z = a[2] * _spow(np.sin(eta), e1)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3) @ R.T + t
    rows, cols = eta.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    faces = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    mesh = trimesh.Trimesh(verts, faces, process=True)
    seed = int(rng.integers(2**31))
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    nrm = mesh.face_normals[face]
    # The parametrisation's winding is not guaranteed: orient normals away from the centre.
    nrm *= np.where(np.sum((pts - t) * nrm, axis=1) < 0, -1.0, 1.0)[:, None]
    return np.asarray(pts), np.asarray(nrm)


class SuperquadricCompleter(Completer):
    """Primitive baseline: one superquadric fitted to the contacts and their normals."""

    name = "superquadric"

    def _predict(
        self, cloud: TactileCloud, n_points: int, n_samples: int, rng: np.random.Generator
    ) -> Belief:
        pts, nrm = cloud.points, cloud.normals
        if len(pts) > MAX_FIT_POINTS:
            keep = rng.choice(len(pts), MAX_FIT_POINTS, replace=False)
            pts, nrm = pts[keep], nrm[keep]
        samples, normals = [], None
        for s in range(n_samples):
            # Sample 0 fits all contacts; the others are bootstrap refits.
            pick = np.arange(len(pts)) if s == 0 else rng.integers(0, len(pts), len(pts))
            theta = fit_superquadric(pts[pick], nrm[pick])
            surf, surf_n = superquadric_surface(theta, n_points, rng)
            samples.append(surf)
            if s == 0:
                normals, theta0 = surf_n, theta
        a, e1, e2, _, t = _unpack(theta0)
        info = {
            "scales_m": a.tolist(),
            "exponents": [float(e1), float(e2)],
            "centre_m": t.tolist(),
        }
        return Belief(
            points=samples[0],
            normals=normals,
            samples=np.stack(samples) if n_samples > 1 else None,
            info=info,
        )


@hookimpl
def tactilekit_register_completers(register):
    register(
        "superquadric",
        SuperquadricCompleter,
        "Baseline: a superquadric fitted to contacts and normals (bootstrap samples)",
        aliases=("primitive",),
    )
