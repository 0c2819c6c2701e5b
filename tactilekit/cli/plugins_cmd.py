"""``tactilekit plugins``: what is installed."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

from ..plugins import KINDS, get_registry
from .common import UI, Debug, Json, Quiet, handle_errors

app = typer.Typer(help="Inspect installed plugins.", no_args_is_help=True)


@app.command("list")
@handle_errors
def list_plugins(
    kind: str = typer.Option(
        None, "--kind", help=f"Only one kind: {', '.join(KINDS)}.", show_default=False
    ),
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Every registered gripper, contact mode, completer and planner, and broken plugins."""
    ui = UI(json=json_, quiet=quiet, debug=debug)
    registry = get_registry()
    if kind is not None and kind not in KINDS:
        from ..errors import UnknownNameError

        raise UnknownNameError("plugin kind", kind, KINDS)
    entries = [e for e in registry.all() if kind is None or e.kind == kind]
    data = {
        "plugins": [e.as_dict() for e in entries],
        "broken": [b.as_dict() for b in registry.broken],
    }

    def render(console: Console) -> None:
        table = Table(title="tactilekit plugins")
        for col in ("kind", "name", "description", "provided by"):
            table.add_column(col)
        for e in entries:
            name = e.name + (f" ({', '.join(e.aliases)})" if e.aliases else "")
            prov = e.provider
            by = f"{prov.distribution} {prov.version}" if prov.distribution else prov.plugin
            table.add_row(KINDS[e.kind][1], name, e.description, by)
        console.print(table)
        for b in registry.broken:
            console.print(f"[red]broken:[/] {b.provider}: {b.error}", highlight=False)

    ui.result(data, render)
