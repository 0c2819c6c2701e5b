"""``tactilekit generate``: the synthetic training dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from .. import defaults
from ..hookspecs import hookimpl
from .common import (
    UI,
    Gripper,
    Seed,
    Sensor,
    Workers,
    command,
    contact_modes,
    local_path,
    names,
    output_folder,
    progress,
    worker_processes,
)


def generate(
    ui: UI,
    out: Path = typer.Option(
        Path("data/primitives"), "--out", "-o", parser=local_path, help="Dataset directory."
    ),
    train: int = typer.Option(100, "--train", min=0, help="Training meshes per category."),
    val: int = typer.Option(15, "--val", min=0, help="Validation meshes per category."),
    test: int = typer.Option(15, "--test", min=0, help="Test meshes per category."),
    interactions: int = typer.Option(20, "--interactions", help="Touches per mesh.", min=1),
    modes: str = typer.Option(
        defaults.DEFAULT_TOUCH_MODE, "--modes", help="Contact modes to draw from, comma-separated."
    ),
    gripper: Gripper = defaults.DEFAULT_GRIPPER,
    categories: str = typer.Option("ball,box,cylinder", "--categories"),
    workers: Workers = 0,
    seed: Seed = 0,
    sensor: Sensor = defaults.DEFAULT_SENSOR,
) -> None:
    """Generate the paper's dataset (resumable: rerun the same command to continue)."""
    from ..data.generate import GenerateConfig, default_workers
    from ..data.generate import generate as run
    from ..errors import InputError, UnknownNameError
    from ..geometry.catalogue import CATEGORIES
    from ..plugins import get_registry

    if train + val + test == 0:
        raise InputError("--train, --val and --test are all 0: there is nothing to generate")
    cats = names(categories, "--categories")
    for c in cats:
        if c not in CATEGORIES:
            raise UnknownNameError("category", c, CATEGORIES)
    mode_names = contact_modes(names(modes, "--modes"), gripper)
    from ..sensor_model import SensorModel

    SensorModel.resolve(sensor)
    n_workers = default_workers() if workers == 0 else worker_processes(ui, workers)
    output_folder(out, "dataset folder")
    cfg = GenerateConfig(
        categories=cats,
        counts={"train": train, "val": val, "test": test},
        interactions=interactions,
        modes=mode_names,
        gripper=get_registry().get("gripper", gripper).name,
        sensor=sensor,
    )
    ui.log(f"generating into {out} with {n_workers} worker(s); Ctrl-C keeps finished shards")
    with progress(ui) as bar:
        task = bar.add_task("shards", total=len(cfg.shards()))
        counts = run(
            out,
            cfg,
            seed=seed,
            workers=n_workers,
            progress=lambda k, n: bar.update(task, completed=k, total=n),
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
    app.command("generate")(command(generate))
