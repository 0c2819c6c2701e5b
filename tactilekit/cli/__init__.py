"""The ``tactilekit`` command line (typer): one module per command group."""

from __future__ import annotations

import os
import sys
import warnings

import typer

from .. import __version__
from . import (
    bench_cmd,
    complete_cmd,
    explore_cmd,
    generate_cmd,
    objects_cmd,
    plugins_cmd,
    record_cmd,
    touch_cmd,
    train_cmd,
)
from .common import EXIT_FAILED, handle_errors, run_app


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tactilekit {__version__}")
        raise typer.Exit()


def build_app() -> typer.Typer:
    """The app with the built-in commands and those plugins add."""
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

    app.add_typer(plugins_cmd.app, name="plugins")
    app.add_typer(objects_cmd.app, name="objects")
    app.add_typer(record_cmd.app, name="record")
    app.command("explore")(handle_errors(explore_cmd.explore))
    app.command("touch")(handle_errors(touch_cmd.touch))
    app.command("generate")(handle_errors(generate_cmd.generate))
    app.command("train")(handle_errors(train_cmd.train))
    app.command("benchmark")(handle_errors(bench_cmd.benchmark))
    app.command("report")(handle_errors(bench_cmd.report))
    app.command("complete")(handle_errors(complete_cmd.complete))
    app.command("eval-completion")(handle_errors(complete_cmd.eval_completion))
    _add_plugin_commands(app)
    return app


def _command_names(app: typer.Typer) -> set[str]:
    names = {c.name or (c.callback.__name__ if c.callback else "") for c in app.registered_commands}
    return names | {g.name for g in app.registered_groups if g.name}


def _add_plugin_commands(app: typer.Typer) -> None:
    from ..plugins import get_registry

    pm = get_registry().plugin_manager
    if pm is None:
        return
    taken = _command_names(app)
    for impl in pm.hook.tactilekit_register_commands.get_hookimpls():
        n_cmd, n_grp = len(app.registered_commands), len(app.registered_groups)
        try:
            impl.function(app=app)
        except Exception as exc:  # one plugin's commands must not take the CLI down
            warnings.warn(f"tactilekit: plugin {impl.plugin_name!r} commands: {exc}", stacklevel=1)
            continue
        for seq, start in ((app.registered_commands, n_cmd), (app.registered_groups, n_grp)):
            for info in list(seq[start:]):
                name = info.name or (getattr(info, "callback", None) or (lambda: 0)).__name__
                if name in taken:
                    seq.remove(info)
                    warnings.warn(
                        f"tactilekit: plugin {impl.plugin_name!r} command {name!r} refused:"
                        " the name is taken",
                        stacklevel=1,
                    )
                taken.add(name)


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
