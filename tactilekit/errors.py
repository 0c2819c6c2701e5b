"""Errors a user can act on.

Every error that reaches the command line derives from :class:`TactilekitError`; the CLI
prints its message as one line and exits with its ``exit_code`` (2 for bad usage or
input, 1 for a failure while running). Anything else is a bug and shows a traceback
under ``--debug``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class TactilekitError(Exception):
    """Base class: a clear, one-line message and an exit code."""

    exit_code: int = 1


class InputError(TactilekitError, ValueError):
    """Bad input from the user: a file, a cloud, a name, an option value (exit 2)."""

    exit_code = 2


class UnknownNameError(InputError, KeyError):
    """A name (object, plugin, ...) that is not registered; lists the known ones."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        close = difflib.get_close_matches(name, self.known, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        avail = ", ".join(self.known) if self.known else "none"
        super().__init__(f"unknown {kind} {name!r}.{hint} Available: {avail}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self.args[0]


class PluginError(TactilekitError):
    """A plugin that is broken or clashes with another one (exit 1)."""


class ExecutionError(TactilekitError, RuntimeError):
    """Something failed while running: a planner, the simulator, a checkpoint (exit 1)."""


class CheckpointError(ExecutionError):
    """A model checkpoint that is missing, corrupt or of another version."""
