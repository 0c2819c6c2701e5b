"""What every command shares: the common options, output, and error handling.

Results go to stdout (a rich table, or JSON with ``--json``); logs and progress go to
stderr, so ``tactilekit ... --json | jq`` always sees clean JSON. Errors are one line
on stderr; exit codes: 0 ok, 1 failed, 2 bad usage or input, 130 interrupted.
"""

from __future__ import annotations

import functools
import json
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console

from ..errors import TactilekitError
from ..jsonable import jsonable

Seed = Annotated[
    int, typer.Option("--seed", help="Random seed; a run is reproducible from seed and options.")
]
Json = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON on stdout.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No logs or progress on stderr.")]
Debug = Annotated[bool, typer.Option("--debug", help="Show tracebacks for errors.")]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def dumps(data: Any) -> str:
    return json.dumps(data, default=jsonable, indent=2)


@dataclass
class UI:
    """Where a command writes: results to stdout, everything else to stderr."""

    json: bool = False
    quiet: bool = False
    debug: bool = False

    def __post_init__(self) -> None:
        self.out = Console(soft_wrap=True)
        self.err = Console(stderr=True, quiet=self.quiet)

    def log(self, message: str) -> None:
        self.err.print(message)

    def result(self, data: Any, render: Callable[[Console], None] | None = None) -> None:
        """Print ``data`` as JSON with --json, else call ``render`` (or print it)."""
        if self.json or render is None:
            sys.stdout.write(dumps(data) + "\n")
            sys.stdout.flush()
        else:
            render(self.out)


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a command's exceptions into one clear line and the right exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = bool(kwargs.get("debug"))
        err = Console(stderr=True, soft_wrap=True)
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except TactilekitError as exc:
            if debug:
                traceback.print_exc()
            err.print(f"[bold red]error:[/] {exc}", highlight=False, markup=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err.print("interrupted; finished results are kept", highlight=False)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except Exception as exc:
            if debug:
                traceback.print_exc()
            hint = "" if debug else " (run with --debug for the traceback)"
            err.print(f"[bold red]error:[/] {type(exc).__name__}: {exc}{hint}", highlight=False)
            raise typer.Exit(EXIT_FAILED) from None

    return wrapper


def rng_from_seed(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)
