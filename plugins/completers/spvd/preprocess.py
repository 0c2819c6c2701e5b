"""Input checks, normal estimation and the paper's per-sample normalisation (numpy only).

Shared by the completer (inference) and the training loop, so both see exactly the same
preprocessing.
"""

from __future__ import annotations

import numpy as np

from tactilekit.completion import estimate_normals, prepare_cloud
from tactilekit.errors import InputError

__all__ = ["SCALES", "check_cloud", "estimate_normals", "normalization"]


# One set of checks for every completer: the same bad cloud gets the same message.
check_cloud = prepare_cloud


#: The two scale definitions a checkpoint may name (its ``normalization.scale``).
SCALES = ("rms-norm", "std-norm")


def normalization(
    points: np.ndarray, lam: float, scale: str = "rms-norm"
) -> tuple[np.ndarray, float]:
    """Per-sample normalisation (the paper's eq. 1-2) fitted to the measured cloud.

    ``P'' = (P - mean) / (lam * sigma)``. With ``scale="std-norm"``, ``sigma`` is the
    paper's literal ``std(|P'|)`` (population std of the centred points' norms, from
    :func:`tactilekit.geometry.fit_normalization`). With ``"rms-norm"`` (the default)
    it is ``sqrt(mean |P'|^2)``, the RMS of the norms. The literal form is the spread
    of the norms about *their* mean: it goes to zero for contacts all around a ball
    (every norm is the radius), so a well-covered ball would be blown up by a large,
    noisy factor exactly when exploration is going well; the RMS form never degenerates
    for distinct points and is SPVD's scalar-std normalisation up to sqrt(3). On the
    synthetic training distribution the ratio of the target's RMS radius to sigma has
    p1-p99 0.96-3.7 with rms-norm and 3.2-15.7 with std-norm.

    Parameters
    ----------
    points : (m, 3) float64
        The measured contacts.
    lam : float
        lambda: larger values shrink the normalised cloud.
    scale : {"rms-norm", "std-norm"}

    Returns
    -------
    mean : (3,) float64
    scale : float
        ``lam * sigma``; normalised = (P - mean) / scale, world = normalised * scale + mean.
    """
    pts = np.asarray(points, np.float64)
    if scale == "std-norm":
        from tactilekit.geometry import fit_normalization

        fitted = fit_normalization(pts, lam)
        return np.array(fitted.center), float(fitted.scale)
    if scale != "rms-norm":
        raise InputError(f"unknown normalisation scale {scale!r}; use one of {SCALES}")
    mean = pts.mean(axis=0)
    sigma = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    if not sigma > 0.0:
        raise InputError("cannot normalise a cloud whose points are all identical")
    return mean, lam * sigma
