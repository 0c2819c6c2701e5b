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
#: Weight of the normal residual against the radial one (m per unit of 1 - cos).
NORMAL_WEIGHT = 0.01
#: Weights (per sqrt(n) contacts) of the priors on the exponents and on the log-scales.
EXPONENT_PRIOR, SCALE_PRIOR = 1e-3, 2e-3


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
    normal = NORMAL_WEIGHT * (1.0 - np.sum(grad * nrm, axis=1))
    return np.concatenate([radial, normal, _prior(theta, len(pts), r0)])


def _prior(theta: np.ndarray, n: int, r0: float) -> np.ndarray:
    # Priors towards an ellipsoid of the first-guess radius: a one-sided patch leaves
    # the far extents unconstrained. Weighted by sqrt(n) so that a scale off by a factor
    # e costs as much as a 2 mm radial error at every contact.
    w = np.sqrt(n)
    return np.r_[
        EXPONENT_PRIOR * w * (theta[3:5] - 1.0), SCALE_PRIOR * w * (theta[:3] - np.log(r0))
    ]


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotation_derivatives(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """dR/dv_i (3, 3, 3) of the rotation matrix R (3, 3) of rotation vector v (3,)
    (Gallego and Yezzi, "A compact formula for the derivative of a 3-D rotation in
    exponential coordinates", 2015)."""
    th2 = float(v @ v)
    if th2 < 1e-16:  # the limit at the identity
        return np.stack([_skew(e) @ R for e in np.eye(3)])
    K = _skew(v)
    cross = K @ (np.eye(3) - R)  # column i: v x (I - R) e_i
    return np.stack([(v[i] * K + _skew(cross[:, i])) @ R / th2 for i in range(3)])


def _jacobian(theta: np.ndarray, pts: np.ndarray, nrm: np.ndarray, r0: float) -> np.ndarray:
    """The analytic Jacobian (2n + 5, 11) of :func:`_residuals`.

    Each residual is first differentiated by the superquadric's own variables and the
    contact's local coordinates (8 columns: log-scales, exponents, local x, y, z), then
    chained through the local coordinates to the rotation and the translation. A
    numerical Jacobian costs 11 more residual calls per step, most of the fit's time.
    """
    a, e1, e2, R, t = _unpack(theta)
    d = pts - t
    local = d @ R
    n = len(pts)
    sign = np.sign(local)
    F, g = _inside_outside(local, a, e1, e2)
    q = np.abs(local) / a + 1e-12
    lq = np.log(q)
    # d log q_j: by its log-scale (-1 but for the offset) and by its local coordinate.
    dlq = np.zeros((n, 3, 8))
    for j in range(3):
        dlq[:, j, j] = -(q[:, j] - 1e-12) / q[:, j]
        dlq[:, j, 5 + j] = sign[:, j] / (a[j] * q[:, j])
    k = e2 / e1
    xy = q[:, :2] ** (2 / e2)
    z = q[:, 2] ** (2 / e1)
    s = xy[:, 0] + xy[:, 1]
    ls = np.log(s)
    dlns = (2 / e2) * np.einsum("ni,nip->np", xy / s[:, None], dlq[:, :2])
    dlns[:, 4] -= (2 / e2**2) * np.sum(xy * lq[:, :2], axis=1) / s
    dk = np.zeros(8)
    dk[3:5] = -e2 / e1**2, 1 / e1
    dz = z[:, None] * (2 / e1) * dlq[:, 2]
    dz[:, 3] -= z * lq[:, 2] * 2 / e1**2
    dF = (s**k)[:, None] * (k * dlns + ls[:, None] * dk) + dz
    norm = np.linalg.norm(local, axis=1)
    G = F ** (-e1 / 2)
    dG = -G[:, None] * (e1 / 2) * dF / F[:, None]
    dG[:, 3] -= G * 0.5 * np.log(F)
    drad = -norm[:, None] * dG
    drad[:, 5:] += (1 - G)[:, None] * local / norm[:, None]
    # The normal term, through the log-derivatives of the unnormalised gradient g.
    dlg = np.empty((n, 3, 8))
    for j in range(2):
        dlg[:, j] = (k - 1) * dlns + ls[:, None] * dk + (2 / e2 - 1) * dlq[:, j]
        dlg[:, j, 4] -= lq[:, j] * 2 / e2**2
        dlg[:, j, j] -= 1.0
    dlg[:, 2] = (2 / e1 - 1) * dlq[:, 2]
    dlg[:, 2, 3] -= lq[:, 2] * 2 / e1**2
    dlg[:, 2, 2] -= 1.0
    m = nrm @ R  # the contact normal in the local frame
    gn = np.linalg.norm(g, axis=1)
    gh = g / gn[:, None]
    side = (m - gh * np.sum(gh * m, axis=1, keepdims=True)) * g / gn[:, None]
    dnormal = -NORMAL_WEIGHT * np.einsum("ni,nip->np", side, dlg)
    # Chain the local coordinates to rotation and translation; the normal term also
    # turns with m.
    dR = _rotation_derivatives(theta[5:8], R)
    dl_rot = np.einsum("nj,mjk->nkm", d, dR)  # (n, 3 local, 3 rotvec)
    dm_rot = np.einsum("nj,mjk->nkm", nrm, dR)
    J = np.empty((2 * n + 5, 11))
    for rows, dX in ((slice(0, n), drad), (slice(n, 2 * n), dnormal)):
        J[rows, :5] = dX[:, :5]
        J[rows, 5:8] = np.einsum("nk,nkm->nm", dX[:, 5:], dl_rot)
        J[rows, 8:] = -dX[:, 5:] @ R.T
    J[n : 2 * n, 5:8] -= NORMAL_WEIGHT * np.einsum("nk,nkm->nm", gh, dm_rot)
    w = np.sqrt(n)
    J[2 * n :] = 0.0
    J[2 * n, 3] = J[2 * n + 1, 4] = EXPONENT_PRIOR * w
    J[2 * n + 2 :, :3] = SCALE_PRIOR * w * np.eye(3)
    return J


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
        jac=_jacobian,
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
