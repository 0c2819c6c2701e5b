"""Results store: one JSON line per finished trial, appended atomically.

A line is written with a single ``write`` of the whole line followed by ``fsync``, so a
crash leaves at most one truncated last line. Reading skips lines that do not parse
(reported) and lines of another schema version (kept in the file, not counted as done,
so their trials run again), which makes every run resumable and no finished result
lost.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..jsonable import jsonable

RESULTS_SCHEMA_VERSION = 1


@dataclass
class StoreContents:
    results: list[dict[str, Any]] = field(default_factory=list)
    corrupt_lines: list[int] = field(default_factory=list)
    other_version: int = 0

    @property
    def done(self) -> set[str]:
        return {r["key"] for r in self.results if r.get("status") == "ok"}


def read_store(path: str | Path) -> StoreContents:
    out = StoreContents()
    path = Path(path)
    if not path.exists():
        return out
    with open(path, encoding="utf-8", errors="replace") as f:
        for i, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                out.corrupt_lines.append(i)
                continue
            if not isinstance(rec, dict) or "key" not in rec:
                out.corrupt_lines.append(i)
            elif rec.get("schema_version") != RESULTS_SCHEMA_VERSION:
                out.other_version += 1
            else:
                out.results.append(rec)
    return out


def append_result(path: str | Path, record: dict[str, Any]) -> None:
    """Append one result line; a torn previous line is closed off first."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps({"schema_version": RESULTS_SCHEMA_VERSION, **record}, default=jsonable) + "\n"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size:
            with open(path, "rb") as f:
                f.seek(size - 1)
                if f.read(1) != b"\n":  # a crash cut the last line: end it
                    os.write(fd, b"\n")
        os.write(fd, line.encode("utf-8"))
        os.fsync(fd)
    finally:
        os.close(fd)
