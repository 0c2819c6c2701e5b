"""``tactilekit generate``: the synthetic training dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from .. import defaults
from ..hookspecs import hookimpl
from .common import UI, Debug, Json, Quiet, Seed


def generate(
    out: Path = typer.Option(Path("data/primitives"), "--out", "-o", help="Dataset directory."),
    train: int = typer.Option(100, "--train", help="Training meshes per category."),
    val: int = typer.Option(15, "--val", help="Validation meshes per category."),
    test: int = typer.Option(15, "--test", help="Test meshes per category."),
    interactions: int = typer.Option(20, "--interactions", help="Touches per mesh.", min=1),
    modes: str = typer.Option(
        defaults.DEFAULT_TOUCH_MODE, "--modes", help="Contact modes to draw from, comma-separated."
    ),
    gripper: str = typer.Option(defaults.DEFAULT_GRIPPER, "--gripper", "-g"),
    categories: str = typer.Option("ball,box,cylinder", "--categories"),
    workers: int = typer.Option(0, "--workers", "-j", help="Processes (0: one per core, <= 4)."),
    seed: Seed = 0,
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Generate the paper's dataset (resumable: rerun the same command to continue)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from ..data.generate import GenerateConfig, default_workers
    from ..data.generate import generate as run
    from ..geometry.catalogue import CATEGORIES
    from ..plugins import get_registry

    ui = UI(json=json_, quiet=quiet, debug=debug)
    reg = get_registry()
    mode_names = tuple(reg.get("contact_mode", m.strip()).name for m in modes.split(","))
    grip = reg.get("gripper", gripper)
    cats = tuple(c.strip() for c in categories.split(","))
    for c in cats:
        if c not in CATEGORIES:
            from ..errors import UnknownNameError

            raise UnknownNameError("category", c, CATEGORIES)
    for m in mode_names:
        reg.create("contact_mode", m).check(grip.create())
    cfg = GenerateConfig(
        categories=cats,
        counts={"train": train, "val": val, "test": test},
        interactions=interactions,
        modes=mode_names,
        gripper=grip.name,
    )
    n_workers = workers or default_workers()
    ui.log(f"generating into {out} with {n_workers} worker(s); Ctrl-C keeps finished shards")
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=ui.err,
        disable=quiet,
    ) as progress:
        task = progress.add_task("shards", total=len(cfg.shards()))
        counts = run(
            out,
            cfg,
            seed=seed,
            workers=n_workers,
            progress=lambda k, n: progress.update(task, completed=k, total=n),
        )
    data = {"out": str(out), "seed": seed, **counts}
    ui.result(
        data,
        lambda c: c.print(
            f"{sum(counts['meshes'].values())} meshes ({counts['meshes']}), {counts['contacts']}"
            f" contacts in {counts['shards']} shards -> {out}"
        ),
    )


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit generate`` (a built-in, registered like a plugin's commands)."""
    from .common import handle_errors

    app.command("generate")(handle_errors(generate))
