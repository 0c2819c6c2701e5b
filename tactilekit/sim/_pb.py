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
def quiet_stdout(fd: int = 1) -> Iterator[None]:
    """Silence C-level stdout (URDF warnings, V-HACD progress), or ``fd`` 2 for stderr."""
    # the C library writes to file descriptors 1 and 2 whatever sys.stdout/stderr are
    try:
        (sys.stdout if fd == 1 else sys.stderr).flush()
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


# The "pybullet build time" banner goes to stderr in some builds, to stdout in others.
with quiet_stdout(1), quiet_stdout(2):
    import pybullet as p

__all__ = ["p", "quiet_stdout"]
