"""``tactilekit record``: inspect episode recordings."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from ..hookspecs import hookimpl
from .common import UI, command, local_path

app = typer.Typer(help="Inspect MCAP episode recordings.", no_args_is_help=True)


@app.command("show")
@command
def show(
    ui: UI,
    path: Path = typer.Argument(
        ..., parser=local_path, help="An .mcap file written by tactilekit."
    ),
) -> None:
    """Summarise a recording: topics, message counts, duration, metrics; reads cut-off files."""
    from ..record import read_recording

    rec = read_recording(path)
    data = rec.summary()
    data["metrics"] = [m for _, m in rec.iter("/metrics")]

    def render(console: Console) -> None:
        line = Text(f"{path}: ")
        if rec.complete:
            line.append("complete")
        else:
            line.append("cut off (read up to the last flush)", style="yellow")
        line.append(f", {rec.duration:.2f} s")
        console.print(line, highlight=False)
        table = Table()
        table.add_column("topic")
        table.add_column("schema")
        table.add_column("messages", justify="right")
        for topic, t in data["topics"].items():
            table.add_row(topic, t["schema"], str(t["messages"]))
        console.print(table)
        if data["metrics"]:
            keys = [k for k in data["metrics"][0] if k != "timestamp"]
            mt = Table(title="metrics")
            for k in keys:
                mt.add_column(k)
            for m in data["metrics"]:
                mt.add_row(*(_fmt(m.get(k)) for k in keys))
            console.print(mt)

    ui.result(data, render)


def _fmt(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


_group = app


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit record`` (a built-in, registered like a plugin's commands)."""
    app.add_typer(_group, name="record")
