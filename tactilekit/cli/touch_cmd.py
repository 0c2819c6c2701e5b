"""``tactilekit touch``: one interaction with an object."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from .. import defaults
from ..hookspecs import hookimpl
from .common import UI, Debug, Json, Quiet, Seed, rng_from_seed


def touch(
    gripper: str = typer.Option(
        defaults.DEFAULT_GRIPPER, "--gripper", "-g", help="Gripper plugin."
    ),
    mode: str = typer.Option(
        defaults.DEFAULT_TOUCH_MODE,
        "--mode",
        "-m",
        help="Contact mode, a name or alias from `tactilekit plugins list`.",
    ),
    object_: str = typer.Option(
        "ball-small", "--object", "-o", help="Catalogue name or mesh file."
    ),
    units: str = typer.Option("m", "--units", help="Units of a mesh file: m or mm."),
    arm: bool = typer.Option(
        False, "--arm/--floating", help="Mount the gripper on the UR5e, or let it float."
    ),
    direction: str = typer.Option(
        "0,0,1", "--direction", help="Approach from this direction (x,y,z from the object)."
    ),
    standoff_mm: float = typer.Option(40.0, "--standoff-mm", help="Start gap to the object."),
    random_start: bool = typer.Option(
        False, "--random-start", help="Random start pose (seeded) instead of --direction."
    ),
    out: Path = typer.Option(Path("runs/touch"), "--out", help="Output directory."),
    seed: Seed = 0,
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Touch an object once; print contact count and volume; write touch.png and touch.mcap."""
    from ..errors import InputError
    from ..geometry.catalogue import load_object
    from ..plugins import create
    from ..sim.scene import facing_pose, placed, random_start_pose
    from ..touch import record_touch
    from ..touch import touch as run_touch

    ui = UI(json=json_, quiet=quiet, debug=debug)
    rng = rng_from_seed(seed)
    shape = load_object(object_, units=units)
    grip = create("gripper", gripper)
    contact_mode = create("contact_mode", mode)
    try:
        d = np.array([float(v) for v in direction.split(",")])
        assert d.shape == (3,)
    except (ValueError, AssertionError):
        raise InputError(f"--direction must be three numbers x,y,z, got {direction!r}") from None
    where = placed(shape)  # start poses are computed on the object as placed in the world
    start = (
        random_start_pose(where, rng, standoff_mm / 1000)
        if random_start
        else facing_pose(where, d, standoff_mm / 1000)
    )
    ui.log(f"{contact_mode.name} on {shape.name} with {grip.name} ({'arm' if arm else 'floating'})")
    result = run_touch(shape, grip, contact_mode, start, rng, arm=arm)
    files = record_touch(
        result,
        where,
        out,
        {"seed": seed, "object": shape.name, "gripper": grip.name, "mode": contact_mode.name},
    )
    data = {**result.summary(), **files, "object": shape.name, "gripper": grip.name, "seed": seed}
    if not result.interaction.contact:
        ui.log(
            f"no contact within {contact_mode.approach_distance * 1000:.0f} mm ({data['status']})"
        )
    ui.result(
        data,
        lambda c: c.print(
            f"{data['contacts']} contacts, contact volume {data['contact_volume_mm3']:.0f} mm^3,"
            f" {data['sim_time_s']:.2f} s simulated, {data['wall_time_s']:.2f} s wall"
            f" -> {files['picture']}, {files['recording']}"
        ),
    )
    if not result.interaction.contact:
        raise typer.Exit(1)


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit touch`` (a built-in, registered like a plugin's commands)."""
    from .common import handle_errors

    app.command("touch")(handle_errors(touch))
