"""The ``tactilekit`` command line (typer): one module per command group."""

from __future__ import annotations

import os
import sys
import warnings

import typer

from .. import __version__
from .common import EXIT_FAILED, run_app


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tactilekit {__version__}")
        raise typer.Exit()


def build_app() -> typer.Typer:
    """The app with every plugin's commands, tactilekit's own (internal plugins) first."""
    app = typer.Typer(
        name="tactilekit",
        help="Tactile-only 3D shape reconstruction with a dexterous hand.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )

    @app.callback()
    def root(
        version: bool = typer.Option(
            False, "--version", callback=_version, is_eager=True, help="Print the version."
        ),
    ) -> None:
        """Tactile-only 3D shape reconstruction with a dexterous hand."""

    _add_commands(app)
    return app


def _name(info: object) -> str:
    callback = getattr(info, "callback", None)
    return getattr(info, "name", None) or (callback.__name__ if callback else "")


def _add_commands(app: typer.Typer) -> None:
    """Call every ``tactilekit_register_commands``; a name already taken is refused.

    tactilekit's own command modules are internal plugins registered first, so a
    plugin cannot replace a built-in command.
    """
    from ..plugins import get_registry

    registry = get_registry()
    taken: dict[str, object] = {}
    for provider, function in registry.hookimpls("tactilekit_register_commands"):
        n_cmd, n_grp = len(app.registered_commands), len(app.registered_groups)
        try:
            function(app=app)
        except Exception as exc:  # one plugin's commands must not take the CLI down
            registry.add_broken(provider, f"tactilekit_register_commands: {exc!r}")
            warnings.warn(f"tactilekit: {provider} commands: {exc}", stacklevel=1)
            continue
        for seq, start in ((app.registered_commands, n_cmd), (app.registered_groups, n_grp)):
            for info in list(seq[start:]):
                name = _name(info)
                if name in taken:
                    seq.remove(info)
                    why = f"command {name!r} refused: the name is taken by {taken[name]}"
                    registry.add_broken(provider, why)
                    warnings.warn(f"tactilekit: {provider} {why}", stacklevel=1)
                else:
                    taken[name] = provider


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit code."""
    # Before torch is imported anywhere: a spinning OpenMP pool made every torch op up
    # to 10x slower on 2 cores under sustained load.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    app = build_app()
    try:
        return run_app(app, argv, prog_name="tactilekit")
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_FAILED)


if __name__ == "__main__":
    sys.exit(main())
