"""Taxel sensing against the object's signed distance field.

The model (see ``docs/simulator.md``):

* A taxel is a point on a gripper link with an outward skin normal
  (:class:`tactilekit.interfaces.TaxelLayout`). Its world position is the link's world
  pose applied to its position in the link.
* The skin has a thickness, the *skin depth* (default 1 mm): a taxel is **in contact**
  when the object's signed distance at it is below the skin depth,
  ``sdf(taxel) < skin_depth``. A real tactile skin is compliant and a few tenths of a
  millimetre to millimetres thick; the band also absorbs the step size of the motions.
* The measured point is the taxel position in the world; the measured normal is the
  object's outward surface normal there (``shape.normals_at``).
* Pressure grows linearly with how deep the taxel is in the band,
  ``(skin_depth - sdf) / (skin_depth + saturation_depth)`` clipped to [0, 1]: just above
  0 when the object grazes the skin, 1 when the taxel is ``saturation_depth``
  (default 2 mm) inside the object.

A :class:`~tactilekit.sensor_model.SensorModel` makes the readings realistic: a pressure
threshold, dropout, position noise, a per-touch rigid pose error, a latency smear during
motions under contact, and normals estimated from the skin (the array's geometry) or a
plane fit over neighbouring active taxels instead of read from the object. The ``ideal``
model is the exact model above, unchanged. Random draws come from the generator the
sensor is given (the episode's), so seeded runs reproduce.

Everything is vectorised over taxels: one pybullet ``getLinkStates`` call for the links
that carry taxels, one batched transform, one SDF query and one normal query for the
taxels in contact.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..interfaces import TaxelLayout
from ..sensor_model import SensorModel
from ..transforms import rotvec_to_matrix
from ..types import TactileFrame

#: Default skin depth, m: contact when sdf(taxel) < this.
SKIN_DEPTH = 1e-3
#: Default penetration below the surface at which pressure reads 1, m.
SATURATION_DEPTH = 2e-3


def pressure_from_sdf(
    sdf: np.ndarray, skin_depth: float = SKIN_DEPTH, saturation_depth: float = SATURATION_DEPTH
) -> np.ndarray:
    """Pressure proxy in [0, 1] from signed distances ``sdf : (n,)`` (m)."""
    return np.clip((skin_depth - np.asarray(sdf)) / (skin_depth + saturation_depth), 0.0, 1.0)


def contact_frame(
    shape: Any,
    points: np.ndarray,
    sensor_ids: np.ndarray | None = None,
    skin_depth: float = SKIN_DEPTH,
    saturation_depth: float = SATURATION_DEPTH,
    time: float = 0.0,
    sdf: np.ndarray | None = None,
) -> TactileFrame:
    """The tactile frame of taxels at known world positions.

    Parameters
    ----------
    shape : geometry shape
        Anything with ``sdf(points) -> (n,)`` and ``normals_at(points) -> (n, 3)``.
    points : (n, 3) float64
        Taxel positions in the world, m.
    sensor_ids : (n,) int32, optional
        Array of each taxel (zeros when omitted).
    skin_depth, saturation_depth : float
        See the module docstring, m.
    time : float
        Time stamp of the frame, s.
    sdf : (n,) float64, optional
        Signed distances already computed for ``points``.

    Returns
    -------
    TactileFrame
        Only the taxels in contact; ``taxel_ids`` index into ``points``.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    d = np.asarray(shape.sdf(pts), np.float64) if sdf is None else np.asarray(sdf)
    hit = np.flatnonzero(d < skin_depth)
    sid = np.zeros(len(pts), np.int32) if sensor_ids is None else np.asarray(sensor_ids)
    if len(hit) == 0:
        return TactileFrame.empty(time)
    hp = pts[hit]
    normals = np.asarray(shape.normals_at(hp), np.float64).reshape(-1, 3)
    return TactileFrame(
        points=hp,
        normals=normals,
        pressure=pressure_from_sdf(d[hit], skin_depth, saturation_depth),
        sensor_ids=sid[hit].astype(np.int32),
        taxel_ids=hit.astype(np.int32),
        time=time,
    )


def fit_normals(points: np.ndarray, fallback: np.ndarray, radius: float) -> np.ndarray:
    """Normals of a local plane fit over each point's neighbours.

    Parameters
    ----------
    points : (n, 3) float64
        Active taxel positions of one reading, m.
    fallback : (n, 3) float64
        Unit normals to use where the neighbours do not span a plane (fewer than three,
        or collinear); also the side every fitted normal is turned to.
    radius : float
        Neighbourhood radius, m.

    Returns
    -------
    (n, 3) float64 unit normals.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64)
    out = np.array(fallback, np.float64, copy=True)
    n = len(pts)
    if n < 3:
        return out
    pairs = cKDTree(pts).query_pairs(radius, output_type="ndarray")
    i = np.concatenate([np.arange(n), pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([np.arange(n), pairs[:, 1], pairs[:, 0]])
    count = np.bincount(i, minlength=n).astype(np.float64)
    mean = np.zeros((n, 3))
    np.add.at(mean, i, pts[j])
    mean /= count[:, None]
    d = pts[j] - mean[i]
    cov = np.zeros((n, 3, 3))
    np.add.at(cov, i, d[:, :, None] * d[:, None, :])
    w, v = np.linalg.eigh(cov / count[:, None, None])
    # a plane needs three neighbours spread in two directions, not along a line
    ok = (count >= 3) & (w[:, 1] > 1e-2 * np.maximum(w[:, 2], 1e-300))
    nrm = v[:, :, 0]
    nrm *= np.where(np.einsum("ij,ij->i", nrm, out) < 0, -1.0, 1.0)[:, None]
    out[ok] = nrm[ok]
    return out


class TaxelSensor:
    """A gripper's taxel layout evaluated on a :class:`~tactilekit.sim.world.World`.

    Parameters
    ----------
    world : World
    skin_depth, saturation_depth : float
        See the module docstring, m.
    model : SensorModel, str or mapping, optional
        How readings depart from ideal (:meth:`SensorModel.resolve`'s spec; the ``ideal``
        preset when omitted).
    rng : numpy.random.Generator, optional
        Source of the model's random draws (noise, dropout, pose errors); needed only by
        a model that draws, seeded from the episode so runs reproduce.

    Attributes
    ----------
    layout : TaxelLayout
    taxel_links : (n,) int
        pybullet link index of each taxel's link (-1 for the gripper root).
    model : SensorModel
    """

    def __init__(
        self,
        world: Any,
        skin_depth: float = SKIN_DEPTH,
        saturation_depth: float = SATURATION_DEPTH,
        model: SensorModel | str | Mapping[str, Any] | None = None,
        rng: np.random.Generator | None = None,
    ):
        self.world = world
        self.skin_depth = float(skin_depth)
        self.saturation_depth = float(saturation_depth)
        self.model = SensorModel.resolve("ideal" if model is None else model)
        self.rng = np.random.default_rng(0) if rng is None else rng
        layout: TaxelLayout = world.gripper.taxels()
        self.layout = layout
        missing = sorted({str(n) for n in layout.links} - set(world.hand_links))
        if missing:
            from ..errors import InputError

            raise InputError(
                f"taxels are attached to links the gripper URDF does not have: {', '.join(missing)}"
            )
        link_idx = np.array([world.hand_links[str(n)] for n in layout.links], int)
        self.taxel_links = link_idx
        # one pose per distinct link, gathered per taxel: a single batched transform
        self._links, self._inv = np.unique(link_idx, return_inverse=True)
        self._P = layout.positions.copy()
        self._N = layout.normals.copy()
        self._cache_version = -1
        self._pos = np.zeros((len(layout), 3))
        self._nrm = np.zeros((len(layout), 3))
        self._sdf = np.zeros(len(layout))
        # the current touch's rigid pose error (rotation, pivot, translation) and each
        # taxel's position error during it
        self._pose_error: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._offsets: np.ndarray | None = None
        # taxel positions over the current motion under contact: (times, positions)
        self._history: list[tuple[float, np.ndarray]] | None = None

    def __len__(self) -> int:
        return len(self.layout)

    @property
    def sensing_depth(self) -> float:
        """Signed distance (m) below which a taxel's pressure exceeds the model's
        threshold: the skin depth for the ideal model."""
        thr = self.model.pressure_threshold
        return self.skin_depth - thr * (self.skin_depth + self.saturation_depth)

    def _update(self) -> None:
        if self._cache_version == self.world.version:
            return
        T = self.world.hand_link_poses(self._links)  # (L, 4, 4)
        R = T[self._inv, :3, :3]  # (n, 3, 3)
        self._pos = np.einsum("nij,nj->ni", R, self._P) + T[self._inv, :3, 3]
        self._nrm = np.einsum("nij,nj->ni", R, self._N)
        self._sdf = np.asarray(self.world.shape.sdf(self._pos), np.float64)
        self._cache_version = self.world.version

    def positions(self) -> np.ndarray:
        """(n, 3) float64 world positions of every taxel, m."""
        self._update()
        return self._pos

    def skin_normals(self) -> np.ndarray:
        """(n, 3) float64 world skin normals of every taxel (out of the skin)."""
        self._update()
        return self._nrm

    def sdf(self) -> np.ndarray:
        """(n,) float64 signed distance of every taxel to the object, m."""
        self._update()
        return self._sdf

    def sensing(self) -> np.ndarray:
        """(n,) bool: taxels whose pressure exceeds the model's threshold now (no
        dropout: what a force-triggered stop would see)."""
        self._update()
        return self._sdf < self.sensing_depth

    def link_mask(self, links: set[int] | list[int]) -> np.ndarray:
        """(n,) bool: taxels on the given pybullet links."""
        return np.isin(self.taxel_links, list(links))

    # -- the model's per-touch and per-motion state --------------------------------------
    def begin_touch(self) -> None:
        """Draw the errors of a new touch: each taxel's position error and the rigid pose
        error of the arm, both held for the whole touch."""
        m = self.model
        # A taxel reports the centre of its area, not where in it the contact is, and the
        # joint readings that place it err the same way all touch long: a still taxel
        # reads one point, kept once by TactileCloud.unique, not a fresh draw per reading.
        self._offsets = (
            self.rng.normal(0.0, m.position_noise, (len(self), 3))
            if m.position_noise > 0.0
            else None
        )
        if m.pose_error_position == 0.0 and m.pose_error_rotation == 0.0:
            self._pose_error = None
            return
        self._update()
        R = rotvec_to_matrix(self.rng.normal(0.0, m.pose_error_rotation, 3))
        t = self.rng.normal(0.0, m.pose_error_position, 3)
        self._pose_error = (np.asarray(R), self._pos.mean(axis=0), t)

    def begin_motion(self) -> None:
        """Start smearing readings with the latency (a motion under contact begins)."""
        self._history = [] if self.model.latency > 0.0 else None

    def end_motion(self) -> None:
        """Stop smearing: the hand is still again."""
        self._history = None

    def _lagged(self, time: float) -> np.ndarray:
        """(n, 3) taxel positions ``latency`` before ``time`` over the current motion
        (its start when the motion is younger than that)."""
        h = self._history
        assert h is not None
        if h and h[-1][0] == time:
            h[-1] = (time, self._pos.copy())
        else:
            h.append((time, self._pos.copy()))
        t = time - self.model.latency
        times = np.array([e[0] for e in h])
        k = int(np.searchsorted(times, t, side="right"))
        if k == 0:
            return h[0][1]
        if k == len(h):
            return h[-1][1]
        t0, t1 = times[k - 1], times[k]
        a = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return (1.0 - a) * h[k - 1][1] + a * h[k][1]

    def read(self, time: float = 0.0) -> TactileFrame:
        """The taxels in contact now, as a frame stamped ``time`` (s), as the sensor model
        reports them."""
        self._update()
        m = self.model
        if m.is_ideal:
            return contact_frame(
                self.world.shape,
                self._pos,
                self.layout.sensor_ids,
                self.skin_depth,
                self.saturation_depth,
                time,
                sdf=self._sdf,
            )
        lag = self._lagged(time) if self._history is not None else None
        hit = self._sdf < self.sensing_depth
        if m.dropout > 0.0:
            hit &= self.rng.random(len(hit)) >= m.dropout
        idx = np.flatnonzero(hit)
        if len(idx) == 0:
            return TactileFrame.empty(time)
        pts = self._pos[idx].copy()
        if lag is not None:
            # the frame is paired with the kinematics one latency later: each point is
            # reported ahead along its taxel's motion by what it moved in that time
            pts += self._pos[idx] - lag[idx]
        if m.position_noise > 0.0:
            if self._offsets is None:  # a reading before any touch began
                self.begin_touch()
            assert self._offsets is not None
            pts += self._offsets[idx]
        if m.normals == "object":
            nrm = np.asarray(self.world.shape.normals_at(self._pos[idx]), np.float64).reshape(-1, 3)
        else:
            nrm = -self._nrm[idx]  # into the skin = out of the object it presses on
            if m.normals == "fit":
                nrm = fit_normals(pts, nrm, m.fit_radius)
        if self._pose_error is not None:
            R, c, t = self._pose_error
            pts = (pts - c) @ R.T + c + t
            nrm = nrm @ R.T
        return TactileFrame(
            points=pts,
            normals=nrm / np.linalg.norm(nrm, axis=1, keepdims=True),
            pressure=pressure_from_sdf(self._sdf[idx], self.skin_depth, self.saturation_depth),
            sensor_ids=np.asarray(self.layout.sensor_ids)[idx].astype(np.int32),
            taxel_ids=idx.astype(np.int32),
            time=time,
        )
