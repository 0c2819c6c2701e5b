"""Training samples: from a ``tactilekit generate`` dataset, or a synthetic stand-in.

A *source* hands out ``(cloud, gt_points, gt_normals)`` triples: an accumulated (and
possibly truncated) tactile cloud and the true surface. :class:`DatasetSource` reads
the simulator's dataset; :class:`SyntheticSource` makes random primitives
(``tactilekit.geometry.random_primitive``) touched in a few random surface patches,
each patch the points of ``sample_surface`` within a disc around a random surface point,
so the completer can be developed and tested before the simulator's dataset exists.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from tactilekit.data.dataset import TRUNCATIONS
from tactilekit.types import TactileCloud

Sample = tuple[TactileCloud, np.ndarray, np.ndarray]


class SampleSource(Protocol):
    """Anything that yields training samples."""

    def __len__(self) -> int:
        """Samples per epoch."""

    def get(self, index: int, rng: np.random.Generator) -> Sample:
        """Sample ``index`` (0 <= index < len): ``(cloud, gt_points (g, 3), gt_normals)``."""


class DatasetSource:
    """The (record, truncation level) samples of one split of a tactilekit dataset.

    Parameters
    ----------
    root : path
        Dataset directory (``manifest.json`` + shards).
    split : str
    """

    def __init__(self, root: str | Path, split: str = "train"):
        from tactilekit.data import TactileDataset

        self.dataset = TactileDataset(root, split)

    def __len__(self) -> int:
        return len(self.dataset)

    def get(self, index: int, rng: np.random.Generator) -> Sample:
        cloud, rec, _ = self.dataset.sample(index)
        return cloud, np.asarray(rec.gt_points, np.float64), np.asarray(rec.gt_normals, np.float64)


def patch_contacts(
    points: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    n_interactions: int,
    patches: tuple[int, int] = (1, 4),
    radius: tuple[float, float] = (0.08, 0.2),
    per_patch: tuple[int, int] = (10, 50),
) -> TactileCloud:
    """Contacts in random surface discs, grouped into interactions.

    Parameters
    ----------
    points, normals : (n, 3) float64
        A dense surface sample with outward normals.
    n_interactions : int
        Interactions (grasps); each touches ``patches`` discs.
    radius : (float, float)
        Disc radius range, as a fraction of the cloud's bounding-box diagonal.
    per_patch : (int, int)
        Contacts per disc.

    Returns
    -------
    cloud : TactileCloud
        Contacts in order (interaction index and time increase), unit normals.
    """
    size = float(np.linalg.norm(points.max(0) - points.min(0)))
    rows, inter, times = [], [], []
    for i in range(n_interactions):
        for _ in range(int(rng.integers(patches[0], patches[1] + 1))):
            c = points[rng.integers(len(points))]
            r = rng.uniform(*radius) * size
            near = np.flatnonzero(np.linalg.norm(points - c, axis=1) < r)
            k = min(len(near), int(rng.integers(per_patch[0], per_patch[1] + 1)))
            pick = rng.choice(near, k, replace=False)
            rows.append(pick)
            inter.append(np.full(k, i))
            times.append(i + rng.uniform(0, 0.9, k))
    idx = np.concatenate(rows)
    it = np.concatenate(inter).astype(np.int32)
    tm = np.concatenate(times)
    order = np.lexsort((tm, it))
    idx, it, tm = idx[order], it[order], tm[order]
    n = len(idx)
    return TactileCloud(
        points=points[idx],
        normals=normals[idx],
        pressure=np.ones(n),
        sensor_ids=np.full(n, -1, np.int32),
        taxel_ids=np.full(n, -1, np.int32),
        interaction=it,
        time=tm,
    )


class SyntheticSource:
    """Random primitives touched in random patches: a stand-in for the simulator's data.

    Every sample is a fresh shape (so an epoch is a nominal ``epoch_size`` samples),
    placed with a random orientation, touched in 2-10 interactions of 1-4 patches each,
    then truncated in reverse chronological order at a random level of 0-90 %.

    Parameters
    ----------
    categories : sequence of str
        Shape categories for ``random_primitive``.
    n_gt : int
        Ground-truth surface points per sample.
    epoch_size : int
        Nominal samples per epoch (the paper's 3000).
    interactions : (int, int)
        Range of the number of interactions.
    """

    def __init__(
        self,
        categories: Sequence[str] = ("ball", "box", "cylinder"),
        n_gt: int = 2048,
        epoch_size: int = 3000,
        interactions: tuple[int, int] = (2, 10),
        truncations: Sequence[float] = TRUNCATIONS,
    ):
        self.categories = tuple(categories)
        self.n_gt = n_gt
        self.epoch_size = epoch_size
        self.interactions = interactions
        self.truncations = tuple(truncations)

    def __len__(self) -> int:
        return self.epoch_size

    def get(self, index: int, rng: np.random.Generator) -> Sample:
        from tactilekit.geometry import random_primitive

        category = self.categories[int(rng.integers(len(self.categories)))]
        shape = random_primitive(category, rng, rotate=True)
        dense, dense_n = shape.sample_surface(4096, rng)
        n_int = int(rng.integers(self.interactions[0], self.interactions[1] + 1))
        cloud = patch_contacts(dense, dense_n, rng, n_int)
        level = self.truncations[int(rng.integers(len(self.truncations)))]
        cloud = cloud.truncate(level)
        gt, gt_n = shape.sample_surface(self.n_gt, rng)
        return cloud, gt, gt_n
