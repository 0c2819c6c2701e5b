"""Results store: one JSON line per finished trial, appended atomically.

A line is appended whole or not at all (:func:`tactilekit.fileio.append_line`: a write
loop, ``fsync``, and on a full disk the file is cut back to where it was), so a crash
leaves at most one truncated last line and a full disk none. Reading skips lines that do not parse
(reported) and lines of another schema version (kept in the file, not counted as done,
so their trials run again), which makes every run resumable and no finished result
lost.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..fileio import append_line, input_file, output_file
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


#: A results file is a few kB per trial; anything far larger is not one.
MAX_STORE_BYTES = 1024**3


def check_store(path: str | Path) -> Path:
    """Check, before any trial runs, that results can be read from and appended to ``path``."""
    path = Path(path)
    if path.exists() or path.is_symlink():
        input_file(path, "results file", MAX_STORE_BYTES)
    return output_file(path, "results file")


def read_store(path: str | Path) -> StoreContents:
    out = StoreContents()
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return out
    input_file(path, "results file", MAX_STORE_BYTES)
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
    """Append one result line, whole; a torn previous line is closed off first."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps({"schema_version": RESULTS_SCHEMA_VERSION, **record}, default=jsonable)
    append_line(path, line)
