"""``tactilekit objects``: the built-in catalogue and user meshes."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from ..hookspecs import hookimpl
from .common import UI, Units, command, local_path, output_path

app = typer.Typer(help="The object catalogue and user meshes.", no_args_is_help=True)


@app.command("list")
@command
def list_objects_cmd(ui: UI) -> None:
    """The catalogue: the paper's nine test objects (Table I)."""
    from ..geometry.catalogue import list_objects

    specs = list_objects()
    data = {"objects": [spec_dict(s) for s in specs]}

    def render(console: Console) -> None:
        table = Table(title="objects")
        for col in ("name", "category", "variation", "dimensions (mm)", "description"):
            table.add_column(col)
        for s in data["objects"]:
            dims = ", ".join(f"{k}={v:g}" for k, v in s["dimensions_mm"].items())
            table.add_row(s["name"], s["category"], s["variation"], dims, s["description"])
        console.print(table)

    ui.result(data, render)


def spec_dict(spec) -> dict:
    return {
        "name": spec.name,
        "category": spec.category,
        "variation": spec.variation,
        "dimensions_mm": dict(spec.dimensions_mm),
        "description": spec.description,
    }


@app.command("show")
@command
def show(
    ui: UI,
    name: str = typer.Argument(..., help="Catalogue name or a mesh file (STL, OBJ, PLY, GLB)."),
    out: Path = typer.Option(
        Path("object.png"), "--out", "-o", parser=local_path, help="PNG to write."
    ),
    units: Units = "m",
) -> None:
    """Render an object to a PNG and print its size."""
    from ..errors import InputError
    from ..geometry.catalogue import load_object
    from ..viz import render_shape

    if out.suffix.lower() != ".png":
        raise InputError(f"--out {out} must be a .png file")
    shape = load_object(name, units=units)  # reading the input is its check
    output_path(out, "--out", inputs=[Path(name)])
    render_shape(shape, out, title=shape.name)
    lo, hi = shape.bounds
    data = {
        "name": shape.name,
        "category": shape.category,
        "extent_mm": ((hi - lo) * 1000).round(2).tolist(),
        "picture": str(out),
    }
    ui.result(data, lambda c: c.print(f"{shape.name}: extent {data['extent_mm']} mm -> {out}"))


_group = app


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit objects`` (a built-in, registered like a plugin's commands)."""
    app.add_typer(_group, name="objects")
