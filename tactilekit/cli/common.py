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
from rich.text import Text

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
        # Plain text: a file name or a value like "[nan nan nan]" is not rich markup.
        self.err.print(message, markup=False, highlight=False)

    def result(self, data: Any, render: Callable[[Console], None] | None = None) -> None:
        """Print ``data`` as JSON with --json, else call ``render`` (or print it)."""
        if self.json or render is None:
            sys.stdout.write(dumps(data) + "\n")
            sys.stdout.flush()
        else:
            render(self.out)


def print_error(message: str) -> None:
    """``error: message`` on stderr, one line, the message taken as plain text."""
    line = " ".join(message.split())  # one line, whatever the exception text held
    text = Text("error: ", style="bold red")
    text.append(line)
    Console(stderr=True, soft_wrap=True).print(text, highlight=False)


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a command's exceptions into one clear line and the right exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = bool(kwargs.get("debug"))
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except TactilekitError as exc:
            if debug:
                traceback.print_exc()
            print_error(str(exc))
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            Console(stderr=True).print(
                "interrupted; finished results are kept", markup=False, highlight=False
            )
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except Exception as exc:
            if debug:
                traceback.print_exc()
            hint = "" if debug else " (run with --debug for the traceback)"
            print_error(f"{type(exc).__name__}: {exc}{hint}")
            raise typer.Exit(EXIT_FAILED) from None

    return wrapper


def run_app(app: typer.Typer, argv: list[str] | None, prog_name: str) -> int:
    """Run ``app`` and return its exit code; usage errors become one ``error:`` line.

    click's own report of a usage error is a usage line and a boxed message with no
    ``error:`` prefix, which scripts grepping stderr and users skimming it both miss.
    """
    from typer._click import exceptions as click_exc  # typer vendors click

    command = typer.main.get_command(app)
    try:
        rv = command.main(args=argv, prog_name=prog_name, standalone_mode=False)
    except click_exc.NoArgsIsHelpError as exc:
        exc.show()  # the group's help, as for --help
        return EXIT_USAGE
    except click_exc.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else prog_name
        print_error(f"{exc.format_message()} (see '{where} --help')")
        return EXIT_USAGE
    except click_exc.ClickException as exc:
        print_error(exc.format_message())
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    return rv if isinstance(rv, int) else EXIT_OK


def rng_from_seed(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)
