"""What the benchmark scripts share: wall-clock timing of a call, completer arms.

The scripts run as ``python benchmarks/<name>.py``, which puts this folder first on
``sys.path``, so they import it as ``_common``.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from typing import Any


def wall_times(fn: Callable[[], Any], repeats: int, warmup: int = 0) -> list[float]:
    """Wall time of each of ``repeats`` calls of ``fn()`` after ``warmup`` untimed ones, s."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return times


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Fastest of ``repeats`` calls of ``fn()``, s: the figure least disturbed by the machine."""
    return min(wall_times(fn, repeats))


def median_time(fn: Callable[[], Any], repeats: int, warmup: int = 0) -> float:
    """Median wall time of ``repeats`` calls of ``fn()`` after ``warmup`` untimed ones, s."""
    return float(statistics.median(wall_times(fn, repeats, warmup)))


def parse_arm(text: str) -> tuple[str, dict]:
    """``name[:k=v,...]`` -> (plugin name, keyword options)."""
    name, _, rest = text.partition(":")
    options = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"error: arm option {item!r} is not key=value")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return name, options
