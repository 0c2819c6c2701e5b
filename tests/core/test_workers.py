"""Worker counts fit the machine; workers do not outlive their parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from tactilekit.errors import InputError
from tactilekit.workers import available_cores, worker_count


def test_worker_count_caps_and_warns():
    cores = available_cores()
    with pytest.warns(UserWarning, match="more than"):
        assert worker_count(1000) == cores
    assert worker_count(0) == cores
    assert worker_count(1) == 1
    with pytest.raises(InputError, match="-3"):
        worker_count(-3, "-j")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it has finished all the same.
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux-only")
def test_pool_workers_die_when_the_parent_is_killed():
    script = textwrap.dedent(
        """
        import os, sys, time
        from tactilekit.workers import process_pool
        pool = process_pool(1)
        print(pool.submit(os.getpid).result(), flush=True)
        time.sleep(60)
        """
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    assert _alive(worker)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker), "the pool worker outlived its killed parent"
