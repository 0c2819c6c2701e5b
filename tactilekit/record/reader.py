"""Reading episode recordings, including files cut off mid-write."""

from __future__ import annotations

import base64
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..fileio import input_file


@dataclass
class TopicSummary:
    topic: str
    schema: str
    count: int = 0
    first: float = float("inf")
    last: float = float("-inf")


@dataclass
class Recording:
    """What a recording holds.

    Attributes
    ----------
    complete : bool
        False when the file was cut off (a killed run): everything up to the last
        complete record is still read.
    """

    path: Path
    topics: dict[str, TopicSummary] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    messages: list[tuple[str, float, dict[str, Any]]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        if not self.topics:
            return 0.0
        first = min(t.first for t in self.topics.values())
        last = max(t.last for t in self.topics.values())
        return last - first

    def iter(self, topic: str) -> Iterator[tuple[float, dict[str, Any]]]:
        for top, t, msg in self.messages:
            if top == topic:
                yield t, msg

    def summary(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "complete": self.complete,
            "duration_s": round(self.duration, 6),
            "metadata": self.metadata,
            "topics": {
                k: {"schema": v.schema, "messages": v.count} for k, v in sorted(self.topics.items())
            },
        }


def decode_point_cloud(msg: dict[str, Any]) -> dict[str, np.ndarray]:
    """Fields of a ``foxglove.PointCloud`` message as (n,) float arrays by name."""
    raw = np.frombuffer(base64.b64decode(msg["data"]), np.float32)
    n_fields = msg["point_stride"] // 4
    table = raw.reshape(-1, n_fields)
    return {f["name"]: table[:, f["offset"] // 4].astype(np.float64) for f in msg["fields"]}


#: The bytes every MCAP file starts with.
MCAP_MAGIC = b"\x89MCAP0\r\n"


def read_recording(path: str | Path) -> Recording:
    """Read every message of an MCAP recording (JSON encoded), tolerating truncation."""
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = input_file(path, "recording")
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC[: len(head)] or not head:
        raise InputError(f"{path} is not an MCAP recording: it does not start with MCAP's magic")
    rec = Recording(path)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                elif isinstance(record, Message):
                    topic, schema = channels[record.channel_id]
                    t = record.log_time / 1e9
                    s = rec.topics.setdefault(topic, TopicSummary(topic, schema))
                    s.count += 1
                    s.first, s.last = min(s.first, t), max(s.last, t)
                    rec.messages.append((topic, t, json.loads(record.data)))
                elif isinstance(record, Metadata):
                    rec.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, (DataEnd, Footer)):
                    rec.complete = True
        except Exception:
            # The file starts as MCAP, so it is a recording cut off mid-record (a killed
            # run, even one killed before its first flush): what came before is intact.
            rec.complete = False
    return rec
