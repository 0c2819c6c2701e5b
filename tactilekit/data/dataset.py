"""The dataset format of ``tactilekit generate`` and its loader.

A dataset is a directory::

    manifest.json           schema version, seed, config, counts, shards per split
    train-00000.npz ...     shards of MeshRecords (one record = one mesh)

One record holds everything gathered on one mesh: the accumulated contacts of all its
simulated interactions (in order, with their interaction index, so truncation in
reverse chronological order can be applied later), and ground-truth surface points and
normals. Training samples are (record, truncation level) pairs, so the paper's 300
training meshes x 10 truncation levels give its 3000 samples without storing ten copies.

Shard arrays (``S`` records, ``C`` contacts in all):

- ``contact_points`` (C, 3) float32, m; ``contact_normals`` (C, 3) float32;
  ``contact_interaction`` (C,) int16; ``contact_time`` (C,) float32, s;
  ``contact_offsets`` (S + 1,) int64: record i owns rows offsets[i]:offsets[i+1]
- ``gt_points`` (S, G, 3) float32, m; ``gt_normals`` (S, G, 3) float32
- ``category`` (S,) str; ``mesh_id`` (S,) int64; ``dimensions`` (S, 3) float32, m
  (the shape's extents); ``modes`` (S,) str: the contact mode(s) used
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults
from ..errors import InputError
from ..fileio import atomic_write
from ..types import TactileCloud

DATASET_SCHEMA_VERSION = 1
TRUNCATIONS = tuple(round(0.1 * i, 1) for i in range(10))  # 0 %, 10 %, ..., 90 %


@dataclass
class MeshRecord:
    """All contacts gathered on one mesh, and its ground truth.

    Attributes
    ----------
    cloud : TactileCloud
        The accumulated contacts, in the order they were measured (world frame, m).
    gt_points : (g, 3) float32
        Points sampled uniformly on the true surface, m.
    gt_normals : (g, 3) float32
        Their outward normals.
    category : str
        'ball', 'box', 'cylinder' or 'mesh'.
    mesh_id : int
        Index of the mesh within its split.
    dimensions : (3,) float32
        Extents of the shape, m.
    modes : str
        Contact mode name(s), comma-separated.
    """

    cloud: TactileCloud
    gt_points: np.ndarray
    gt_normals: np.ndarray
    category: str
    mesh_id: int
    dimensions: np.ndarray
    modes: str = defaults.DEFAULT_TOUCH_MODE


def write_shard(path: str | Path, records: Sequence[MeshRecord]) -> None:
    """Write ``records`` to one ``.npz`` shard atomically (temp file + rename)."""
    path = Path(path)
    if not records:
        raise InputError("a shard needs at least one record")
    sizes = [len(r.cloud) for r in records]
    arrays: dict[str, Any] = {
        "contact_points": np.concatenate([r.cloud.points for r in records]).astype(np.float32),
        "contact_normals": np.concatenate([r.cloud.normals for r in records]).astype(np.float32),
        "contact_interaction": np.concatenate([r.cloud.interaction for r in records]).astype(
            np.int16
        ),
        "contact_time": np.concatenate([r.cloud.time for r in records]).astype(np.float32),
        "contact_offsets": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        "gt_points": np.stack([r.gt_points for r in records]).astype(np.float32),
        "gt_normals": np.stack([r.gt_normals for r in records]).astype(np.float32),
        "category": np.array([r.category for r in records]),
        "mesh_id": np.array([r.mesh_id for r in records], np.int64),
        "dimensions": np.stack([r.dimensions for r in records]).astype(np.float32),
        "modes": np.array([r.modes for r in records]),
        "schema_version": np.array(DATASET_SCHEMA_VERSION),
    }
    with atomic_write(path) as f:  # a full disk or a kill leaves no torn shard behind
        np.savez_compressed(f, **arrays)


def _read_shard(path: Path) -> list[MeshRecord]:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InputError(f"cannot read dataset shard {path}: {exc}") from None
    version = int(d.get("schema_version", -1))
    if version != DATASET_SCHEMA_VERSION:
        raise InputError(
            f"dataset shard {path} has schema version {version}, this tactilekit reads"
            f" {DATASET_SCHEMA_VERSION}; regenerate it with `tactilekit generate`"
        )
    off = d["contact_offsets"]
    out = []
    for i in range(len(off) - 1):
        s = slice(off[i], off[i + 1])
        n = off[i + 1] - off[i]
        cloud = TactileCloud(
            points=d["contact_points"][s].astype(np.float64),
            normals=d["contact_normals"][s].astype(np.float64),
            pressure=np.ones(n),
            sensor_ids=np.full(n, -1, np.int32),
            taxel_ids=np.full(n, -1, np.int32),
            interaction=d["contact_interaction"][s].astype(np.int32),
            time=d["contact_time"][s].astype(np.float64),
        )
        out.append(
            MeshRecord(
                cloud=cloud,
                gt_points=d["gt_points"][i],
                gt_normals=d["gt_normals"][i],
                category=str(d["category"][i]),
                mesh_id=int(d["mesh_id"][i]),
                dimensions=d["dimensions"][i],
                modes=str(d["modes"][i]),
            )
        )
    return out


def read_manifest(root: str | Path) -> dict[str, Any]:
    """The dataset's manifest; a clear error for a missing or foreign directory."""
    path = Path(root) / "manifest.json"
    if not path.is_file():
        raise InputError(f"{root} is not a tactilekit dataset (no manifest.json)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None
    if manifest.get("schema_version") != DATASET_SCHEMA_VERSION:
        raise InputError(
            f"{path} has schema version {manifest.get('schema_version')}, this tactilekit"
            f" reads {DATASET_SCHEMA_VERSION}"
        )
    return manifest


class TactileDataset:
    """The records of one split, and the (record, truncation) samples built on them.

    Parameters
    ----------
    root : path
        Dataset directory (with ``manifest.json``).
    split : str
        'train', 'val' or 'test'.
    truncations : sequence of float
        Truncation levels; each record yields one sample per level.
    """

    def __init__(
        self, root: str | Path, split: str = "train", truncations: Sequence[float] = TRUNCATIONS
    ):
        self.root = Path(root)
        self.manifest = read_manifest(self.root)
        shards = self.manifest.get("splits", {}).get(split)
        if shards is None:
            raise InputError(f"dataset {root} has no split {split!r}")
        self.split = split
        self.records: list[MeshRecord] = []
        for name in shards:
            self.records.extend(_read_shard(self.root / name))
        self.truncations = tuple(truncations)

    def __len__(self) -> int:
        return len(self.records) * len(self.truncations)

    def sample(self, i: int) -> tuple[TactileCloud, MeshRecord, float]:
        """Sample ``i``: the record's cloud truncated at its level, the record, the level."""
        rec = self.records[i // len(self.truncations)]
        level = self.truncations[i % len(self.truncations)]
        return rec.cloud.truncate(level), rec, level

    def __iter__(self) -> Iterator[tuple[TactileCloud, MeshRecord, float]]:
        for i in range(len(self)):
            yield self.sample(i)


def write_manifest(
    root: str | Path,
    *,
    seed: int,
    config: dict[str, Any],
    splits: dict[str, list[str]],
    counts: dict[str, Any],
    complete: bool,
) -> None:
    """Write ``manifest.json`` atomically; ``complete`` is False while a run is partial."""
    from .. import __version__

    manifest = {
        "schema_version": DATASET_SCHEMA_VERSION,
        "tactilekit_version": __version__,
        "seed": seed,
        "config": config,
        "splits": splits,
        "counts": counts,
        "complete": complete,
    }
    with atomic_write(Path(root) / "manifest.json") as f:
        f.write(json.dumps(manifest, indent=2).encode("utf-8"))
