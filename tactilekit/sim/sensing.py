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

Everything is vectorised over taxels: one pybullet ``getLinkStates`` call for the links
that carry taxels, one batched transform, one SDF query and one normal query for the
taxels in contact.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..interfaces import TaxelLayout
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


class TaxelSensor:
    """A gripper's taxel layout evaluated on a :class:`~tactilekit.sim.world.World`.

    Parameters
    ----------
    world : World
    skin_depth, saturation_depth : float
        See the module docstring, m.

    Attributes
    ----------
    layout : TaxelLayout
    taxel_links : (n,) int
        pybullet link index of each taxel's link (-1 for the gripper root).
    """

    def __init__(
        self, world: Any, skin_depth: float = SKIN_DEPTH, saturation_depth: float = SATURATION_DEPTH
    ):
        self.world = world
        self.skin_depth = float(skin_depth)
        self.saturation_depth = float(saturation_depth)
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

    def __len__(self) -> int:
        return len(self.layout)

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

    def link_mask(self, links: set[int] | list[int]) -> np.ndarray:
        """(n,) bool: taxels on the given pybullet links."""
        return np.isin(self.taxel_links, list(links))

    def read(self, time: float = 0.0) -> TactileFrame:
        """The taxels in contact now, as a frame stamped ``time`` (s)."""
        self._update()
        return contact_frame(
            self.world.shape,
            self._pos,
            self.layout.sensor_ids,
            self.skin_depth,
            self.saturation_depth,
            time,
            sdf=self._sdf,
        )
