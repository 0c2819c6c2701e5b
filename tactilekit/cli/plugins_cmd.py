"""``tactilekit plugins``: what is installed, what is disabled, what is broken and why."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

from ..hookspecs import PLUGIN_API, hookimpl
from ..plugins import KINDS, get_registry
from .common import UI, command

app = typer.Typer(help="Inspect installed plugins.", no_args_is_help=True)


@app.command("list")
@command
def list_plugins(
    ui: UI,
    kind: str = typer.Option(
        None, "--kind", help=f"Only one kind: {', '.join(KINDS)}.", show_default=False
    ),
) -> None:
    """Every registered gripper, contact mode, completer and planner, and broken plugins.

    A broken plugin (it fails to import, is written for another plugin API, raises in a
    hook, or clashes with a name already taken) is listed with the reason; the exit
    code stays 0, as the others work.
    """
    registry = get_registry()
    if kind is not None and kind not in KINDS:
        from ..errors import UnknownNameError

        raise UnknownNameError("plugin kind", kind, KINDS)
    entries = [e for e in registry.all() if kind is None or e.kind == kind]
    disabled = {
        (entry.kind, entry.name): (entry, item)
        for table in registry.disabled.values()
        for entry, item in table.values()
        if kind is None or entry.kind == kind
    }
    data = {
        "plugin_api": PLUGIN_API,
        "plugins": [e.as_dict() for e in entries],
        "disabled": [{**entry.as_dict(), "disabled_by": item} for entry, item in disabled.values()]
        + [
            {"plugin": p.plugin, "distribution": p.distribution, "disabled_by": item}
            for p, item in registry.disabled_plugins
        ],
        "broken": [b.as_dict() for b in registry.broken],
    }

    def render(console: Console) -> None:
        table = Table(title=f"tactilekit plugins (plugin API {PLUGIN_API})")
        for col in ("kind", "name", "description", "provided by"):
            table.add_column(col)
        for e in entries:
            name = e.name + (f" ({', '.join(e.aliases)})" if e.aliases else "")
            prov = e.provider
            by = f"{prov.distribution} {prov.version}" if prov.distribution else prov.plugin
            table.add_row(KINDS[e.kind][1], name, e.description, by)
        console.print(table)
        for p, item in registry.disabled_plugins:
            console.print(f"disabled: {p} (by {item!r})", highlight=False)
        for entry, item in disabled.values():
            label = KINDS[entry.kind][1]
            console.print(f"disabled: {label} {entry.name!r} (by {item!r})", highlight=False)
        for b in registry.broken:
            console.print(f"[red]broken:[/] {b.provider}: {b.error}", highlight=False)

    ui.result(data, render)


_group = app


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit plugins`` (a built-in, registered like a plugin's commands)."""
    app.add_typer(_group, name="plugins")
