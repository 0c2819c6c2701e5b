"""Synthetic tactile datasets: the on-disk format, writing and loading."""

from .dataset import (
    DATASET_SCHEMA_VERSION,
    MeshRecord,
    TactileDataset,
    read_manifest,
    write_manifest,
    write_shard,
)

__all__ = [
    "DATASET_SCHEMA_VERSION",
    "MeshRecord",
    "TactileDataset",
    "read_manifest",
    "write_manifest",
    "write_shard",
]
