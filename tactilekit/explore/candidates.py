"""Where to touch next: candidate palm poses from the belief (paper section IV-A).

1. Coverage distance: for every predicted point, the distance d_min to the nearest
   measured contact.
2. Points farther than a threshold (5 mm) are under-explored; k of them (500) are
   importance-sampled with probability proportional to their information gain.
3. Each becomes a palm pose (:func:`tactilekit.transforms.facing_frame`): the palm
   normal (palm z) points into the surface along the predicted normal, the palm sits a
   standoff away, and its yaw about the normal is uniform at random.
4. Information gain of a candidate: IG = d_min^2 / (2 sigma^2), the self-information of
   a Gaussian "already measured" probability (eq. 6-7). With ``footprint`` > 0 it is
   summed over the predicted points the palm would cover (beyond the paper).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..completion import estimate_normals
from ..errors import InputError
from ..transforms import facing_frame
from ..types import Belief

#: A measured cloud whose contact normals' mean has at least this length was touched from
#: one side only (one face: 1; a closed object touched all round: near 0).
ONE_SIDED = 0.5
#: Least radius of the stand-in ball under a one-sided cloud, m: the hand holds objects
#: of 4-15 cm, larger than most single touches' patches.
SHELL_RADIUS = 0.02


#: Candidates keep this far above the support the object stands on, m (the support's
#: contact patch and the belief's overshoot onto the post are not explorable surface).
FLOOR_MARGIN = 0.005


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


def palm_poses(
    targets: np.ndarray, normals: np.ndarray, yaw: np.ndarray, standoff: float
) -> np.ndarray:
    """Deprecated: :func:`tactilekit.transforms.facing_frame` (its yaw is this one's
    minus pi/2). Palm frames (k, 4, 4) facing ``targets`` against ``normals``."""
    warnings.warn(
        "palm_poses is deprecated and goes in the next version; use "
        "tactilekit.transforms.facing_frame(targets, normals, yaw - pi / 2, standoff)",
        DeprecationWarning,
        stacklevel=2,
    )
    return facing_frame(targets, normals, np.asarray(yaw) - np.pi / 2, standoff)


def sample_candidates(
    belief: Belief,
    measured: np.ndarray,
    rng: np.random.Generator,
    config: CandidateConfig | None = None,
    floor: float | None = None,
) -> Candidates:
    """Importance-sample candidate palm poses at under-explored predicted points.

    Parameters
    ----------
    belief : Belief
        The current predicted shape (normals estimated when it has none).
    measured : (m, 3) float64
        Every contact measured so far.
    floor : float, optional
        Height (world z, m) of the support the object stands on (a post's top, the
        table): predicted points below ``floor + FLOOR_MARGIN`` are not candidates.
        There the object rests on its support or the belief has put surface where the
        support is; an approach aimed there passes the predicted surface and meets the
        post or the object's underside with a link without taxels, and senses nothing
        (issue 13: most of palm-rolling's empty touches on the boxes).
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
    if floor is not None:
        far = far[pred[far, 2] >= floor + FLOOR_MARGIN]
    if len(far) == 0:
        empty = np.zeros((0, 3))
        return Candidates(np.zeros((0, 4, 4)), empty, np.zeros(0), np.zeros(0))
    p = ig_point[far] / ig_point[far].sum()
    pick = rng.choice(far, size=cfg.k, replace=True, p=p)
    # Yaw is uniform on the circle. The quarter turn keeps each seed's candidates what
    # they were when this module measured yaw from (reference axis x palm normal), a
    # quarter turn from facing_frame's reference, so recorded episodes replay.
    yaw = rng.uniform(-np.pi, np.pi, size=len(pick)) - np.pi / 2
    poses = facing_frame(pred[pick], normals[pick], yaw, cfg.standoff)
    return Candidates(poses, pred[pick], ig_point[pick], d_min[pick])


def one_sided(normals: np.ndarray) -> bool:
    """Whether contacts with these unit ``normals`` (m, 3) lie on one side of the object.

    Their mean's length is at least :data:`ONE_SIDED`: a patch or a face, not a shape
    that a belief lying within the coverage threshold of them could have closed.
    """
    nrm = np.asarray(normals, np.float64)
    return bool(len(nrm)) and float(np.linalg.norm(nrm.mean(axis=0))) >= ONE_SIDED


def shell_candidates(
    measured: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    config: CandidateConfig | None = None,
    floor: float | None = None,
    n: int = 512,
) -> Candidates:
    """Candidates on a ball standing in for the object behind a one-sided cloud.

    When the belief lies within the coverage threshold of what was measured (a completer
    that returned little more than the measured patch) but the contacts were all touched
    from one side (:func:`one_sided`), "nothing left to explore" is wrong. The object
    lies behind the patch, so the stand-in is a ball tangent to the contacts' mean plane
    at their centroid, on the side opposite their mean normal, of radius the patch's
    half extent (at least :data:`SHELL_RADIUS`). Its surface is explored as a belief
    would be (:func:`sample_candidates`): the points farthest from the patch gain most.

    Parameters
    ----------
    measured : (m, 3) float64
        Every contact measured so far.
    normals : (m, 3) float64
        Their unit outward normals.
    n : int
        Points on the ball (a Fibonacci lattice).
    """
    pts = np.asarray(measured, np.float64)
    mean_normal = np.asarray(normals, np.float64).mean(axis=0)
    mean_normal /= max(float(np.linalg.norm(mean_normal)), 1e-12)
    centroid = pts.mean(axis=0)
    radius = max(0.5 * float(np.ptp(pts, axis=0).max()), SHELL_RADIUS)
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z**2)
    dirs = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    ball = Belief(points=centroid - radius * mean_normal + radius * dirs, normals=dirs)
    return sample_candidates(ball, pts, rng, config, floor)
