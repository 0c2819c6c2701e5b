"""pybullet, imported without its C-level banner, and a way to silence it later.

pybullet prints "pybullet build time: ..." on import and warnings while loading URDFs
straight to file descriptor 1 from C. That would corrupt machine-readable output (a
``--json`` line on stdout), so those calls run with fd 1 pointed at /dev/null and the C
buffers flushed before it is restored.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library handle on this platform
        pass


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (pybullet's banner, URDF warnings, V-HACD progress)."""
    fd = 1  # the C library writes to file descriptor 1 whatever sys.stdout is
    try:
        sys.stdout.flush()
        saved = os.dup(fd)
    except (OSError, ValueError, AttributeError):  # no fd 1 / no sys.stdout (embedded)
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
            _flush_c_stdout()
    finally:
        os.dup2(saved, fd)
        os.close(saved)


with quiet_stdout():
    import pybullet as p

__all__ = ["p", "quiet_stdout"]
