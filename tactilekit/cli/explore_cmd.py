"""``tactilekit explore``: one exploration episode."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from .. import defaults
from ..hookspecs import hookimpl
from .common import (
    N_TRIALS,
    UI,
    Completer,
    Gripper,
    Mode,
    Object,
    OutDir,
    Planner,
    Seed,
    Sensor,
    Units,
    command,
    output_folder,
)


def explore(
    ui: UI,
    gripper: Gripper = defaults.DEFAULT_GRIPPER,
    mode: Mode = defaults.DEFAULT_MODE,
    object_: Object = defaults.DEFAULT_OBJECT,
    units: Units = "m",
    completer: Completer = defaults.DEFAULT_COMPLETER,
    planner: Planner = defaults.DEFAULT_PLANNER,
    policy: str = typer.Option(
        "coverage", "--policy", help="coverage (the paper's) or spread (diffusion samples)."
    ),
    max_interactions: int = typer.Option(20, "--max-interactions", min=1),
    trial: int = typer.Option(
        0, "--trial", min=0, max=N_TRIALS - 1, help="Initial robot pose (0-4)."
    ),
    arm: bool = typer.Option(
        defaults.ARM, "--arm/--floating", help="UR5e with IK and planning, or a floating hand."
    ),
    out: OutDir = Path("runs/explore"),
    seed: Seed = 0,
    sensor: Sensor = defaults.DEFAULT_SENSOR,
) -> None:
    """Explore an object by touch until the predicted shape converges.

    Writes episode.mcap (open it in Foxglove), summary.json, episode.png, the contacts
    and beliefs as PLY and the final belief as a mesh (PLY, OBJ) to --out.
    """
    from ..explore.episode import ExploreConfig
    from ..explore.run import EpisodeSpec, run_episode
    from ..geometry.catalogue import check_object
    from ..plugins import get_registry

    check_object(object_, units)
    from ..sensor_model import SensorModel

    SensorModel.resolve(sensor)
    reg = get_registry()
    for kind, name in (
        ("gripper", gripper),
        ("contact_mode", mode),
        ("completer", completer),
        ("planner", planner),
    ):
        reg.get(kind, name)
    output_folder(out, "--out folder")
    spec = EpisodeSpec(
        object=object_,
        gripper=gripper,
        mode=mode,
        completer=completer,
        planner=planner,
        trial=trial,
        seed=seed,
        units=units,
        sensor=sensor,
    )
    cfg = ExploreConfig(max_interactions=max_interactions, policy=policy, arm=arm)

    def progress(row: dict) -> None:
        ch = row.get("chamfer_mm")
        ui.log(
            f"interaction {row['interaction']:2d} {row['mode']:<14} {row['contacts']:5d} contacts"
            f"  {row['contact_volume_mm3']:6.0f} mm^3"
            + (f"  chamfer {ch:6.2f} mm" if ch is not None else "")
            + (f"  decision {row['decision_s']:.1f} s" if "decision_s" in row else "")
        )

    ui.log(
        f"exploring {object_} with {gripper}, {mode}, {completer}, {planner}"
        f" ({'arm' if arm else 'floating'}), {sensor} sensing, seed {seed}"
    )
    _, summary = run_episode(spec, cfg, out=out, on_interaction=progress)
    data = {k: v for k, v in summary.items() if k != "per_interaction"} | {
        "out": str(out),
        "recording": str(out / "episode.mcap"),
        "summary": str(out / "summary.json"),
        "picture": str(out / "episode.png"),
    }

    def render(console: Console) -> None:
        t = Table(title=f"{object_}: {summary['stop_reason']}")
        t.add_column("interactions", justify="right")
        t.add_column("final Chamfer (mm)", justify="right")
        t.add_column("F-score@5mm", justify="right")
        t.add_column("contact volume / interaction (mm^3)", justify="right")
        t.add_column("time (s)", justify="right")
        ch, fs = summary["final_chamfer_mm"], summary["final_fscore"]
        t.add_row(
            str(summary["interactions"]),
            "-" if ch is None else f"{ch:.2f}",
            "-" if fs is None else f"{fs:.3f}",
            f"{summary['contact_volume_per_interaction_mm3']:.0f}",
            f"{summary['wall_time_s']:.1f}",
        )
        console.print(t)
        console.print(f"-> {data['recording']}, {data['summary']}, {data['picture']}")
        if data.get("exports"):
            names = ", ".join(Path(f).name for f in data["exports"])
            console.print(f"   and {names} (docs/outputs.md)", markup=False, highlight=False)

    ui.result(data, render)
    if summary["stop_reason"] == "no-contact":
        raise typer.Exit(1)


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """Built-in commands, registered like a plugin's."""
    app.command("explore")(command(explore))
