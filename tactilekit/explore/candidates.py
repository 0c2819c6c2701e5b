"""Where to touch next: candidate palm poses from the belief (paper section IV-A).

1. Coverage distance: for every predicted point, the distance d_min to the nearest
   measured contact.
2. Points farther than a threshold (5 mm) are under-explored; k of them (500) are
   importance-sampled with probability proportional to their information gain.
3. Each becomes a palm pose: the palm normal (palm z) points into the surface along the
   predicted normal, the palm sits a standoff away, and its yaw about the normal is
   uniform at random.
4. Information gain of a candidate: IG = d_min^2 / (2 sigma^2), the self-information of
   a Gaussian "already measured" probability (eq. 6-7). With ``footprint`` > 0 it is
   summed over the predicted points the palm would cover (beyond the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..completion import estimate_normals
from ..errors import InputError
from ..types import Belief


@dataclass
class CandidateConfig:
    """Parameters of candidate generation (SI units).

    Attributes
    ----------
    threshold : float
        Coverage distance above which a predicted point is under-explored (5 mm).
    k : int
        Number of candidates importance-sampled (500).
    sigma : float
        Bandwidth of the Gaussian kernel of the information gain, m.
    standoff : float
        Distance of the palm from the predicted surface at the start pose, m.
    footprint : float
        Radius over which IG is summed; 0 keeps the paper's single-point IG, m.
    """

    threshold: float = 0.005
    k: int = 500
    sigma: float = 0.01
    standoff: float = 0.05
    footprint: float = 0.0


@dataclass
class Candidates:
    """Candidate start poses and their information gain.

    Attributes
    ----------
    poses : (k, 4, 4) float64
        Palm frames in the world.
    targets : (k, 3) float64
        The predicted surface point each candidate aims at.
    ig : (k,) float64
        Information gain of each candidate.
    d_min : (k,) float64
        Coverage distance of each target, m.
    """

    poses: np.ndarray
    targets: np.ndarray
    ig: np.ndarray
    d_min: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)


def information_gain(d_min: np.ndarray, sigma: float) -> np.ndarray:
    """IG = d_min^2 / (2 sigma^2) = -log exp(-d_min^2 / (2 sigma^2)) (eqs. 6-7)."""
    return np.asarray(d_min) ** 2 / (2.0 * sigma**2)


def palm_poses(targets: np.ndarray, normals: np.ndarray, yaw: np.ndarray, standoff: float):
    """Palm frames (k, 4, 4) facing ``targets`` along ``-normals`` from ``standoff`` away.

    Parameters
    ----------
    targets : (k, 3) float64
    normals : (k, 3) float64
        Outward surface normals at the targets (unit).
    yaw : (k,) float64
        Rotation of the palm about its normal, rad.
    """
    z = -normals / np.linalg.norm(normals, axis=1, keepdims=True)
    # Any vector not parallel to z gives a reference x; yaw then turns it about z.
    ref = np.where(np.abs(z[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    x0 = np.cross(ref, z)
    x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
    y0 = np.cross(z, x0)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * x0 + s * y0
    y = np.cross(z, x)
    T = np.tile(np.eye(4), (len(targets), 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, z
    T[:, :3, 3] = targets - standoff * z
    return T


def sample_candidates(
    belief: Belief,
    measured: np.ndarray,
    rng: np.random.Generator,
    config: CandidateConfig | None = None,
) -> Candidates:
    """Importance-sample candidate palm poses at under-explored predicted points.

    Parameters
    ----------
    belief : Belief
        The current predicted shape (normals estimated when it has none).
    measured : (m, 3) float64
        Every contact measured so far.
    """
    cfg = config or CandidateConfig()
    pred = belief.points
    if len(measured) == 0:
        raise InputError("candidates need at least one measured contact")
    normals = belief.normals if belief.normals is not None else estimate_normals(pred)
    d_min, _ = cKDTree(measured).query(pred)
    ig_point = information_gain(d_min, cfg.sigma)
    if cfg.footprint > 0:
        tree = cKDTree(pred)
        ig_point = np.array([ig_point[i].sum() for i in tree.query_ball_point(pred, cfg.footprint)])
    far = np.flatnonzero(d_min > cfg.threshold)
    if len(far) == 0:
        empty = np.zeros((0, 3))
        return Candidates(np.zeros((0, 4, 4)), empty, np.zeros(0), np.zeros(0))
    p = ig_point[far] / ig_point[far].sum()
    pick = rng.choice(far, size=cfg.k, replace=True, p=p)
    yaw = rng.uniform(-np.pi, np.pi, size=len(pick))
    poses = palm_poses(pred[pick], normals[pick], yaw, cfg.standoff)
    return Candidates(poses, pred[pick], ig_point[pick], d_min[pick])
