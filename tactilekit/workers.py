"""Worker processes that fit the machine and die with their parent.

``-j 1000`` on a 2-core machine once forked 200 workers that finished nothing, and a
killed parent left them running. :func:`worker_count` caps a request at the cores
there are (with a warning), and :func:`process_pool` starts workers that give each
trial a fixed share of the cores as torch threads and end when the parent ends.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor

from .errors import InputError

#: prctl(2) option: the signal a process gets when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def available_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's total)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def worker_count(requested: int, what: str = "--workers") -> int:
    """``requested`` workers capped at the available cores; 0 means one per core.

    Raises InputError for a negative count. More workers than cores only queue on the
    same cores and multiply memory, so the cap warns rather than obeys.
    """
    if requested < 0:
        raise InputError(f"{what} must be 0 (one per core) or more, got {requested}")
    cores = available_cores()
    if requested == 0:
        return cores
    if requested > cores:
        warnings.warn(
            f"{what} {requested} is more than the {cores} core(s) here; using {cores}",
            stacklevel=2,
        )
        return cores
    return requested


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        except (OSError, AttributeError):  # no prctl: the pool's own shutdown remains
            pass


def init_worker(threads: int) -> None:
    """Set up a pool worker: its torch threads, and death with its parent."""
    _die_with_parent()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        import torch
    except ImportError:  # torch is only needed by some completers
        return
    torch.set_num_threads(threads)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes, each with its share of the cores as threads.

    N workers each with an all-core torch thread pool oversubscribe a small machine
    and every task slows down.
    """
    threads = max(1, available_cores() // max(1, workers))
    return ProcessPoolExecutor(max_workers=workers, initializer=init_worker, initargs=(threads,))
