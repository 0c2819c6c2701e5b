"""``tactilekit complete`` and ``tactilekit eval-completion``."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from .. import defaults
from ..hookspecs import hookimpl
from .common import UI, Debug, Json, Quiet, Seed, rng_from_seed

CompleterOpt = typer.Option(
    defaults.DEFAULT_COMPLETER, "--completer", "-c", help="Completer plugin name."
)


def complete(
    input: Path = typer.Argument(..., help="Tactile cloud: PLY (x y z [nx ny nz]) or NPZ."),
    out: Path = typer.Option(Path("pred.ply"), "--out", "-o", help="Output .ply or .npz."),
    completer: str = CompleterOpt,
    points: int = typer.Option(2048, "--points", min=16, help="Points to predict."),
    samples: int = typer.Option(1, "--samples", min=1, help="Samples drawn in one batch."),
    seed: Seed = 0,
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Complete a sparse tactile cloud into a dense shape (normals estimated if missing)."""
    from ..cloud_io import read_cloud, write_cloud
    from ..plugins import create

    ui = UI(json=json_, quiet=quiet, debug=debug)
    cloud = read_cloud(input)
    model = create("completer", completer)
    belief = model.complete(cloud, n_points=points, n_samples=samples, rng=rng_from_seed(seed))
    write_cloud(out, belief.points, belief.normals)
    if belief.samples is not None:
        np_out = out.with_suffix(".samples.npz")
        import numpy as np

        np.savez(np_out, samples=belief.samples)
    data = {
        "input_points": len(cloud),
        "output_points": len(belief.points),
        "samples": samples,
        "completer": completer,
        "time_s": belief.info["time_s"],
        "out": str(out),
    }
    ui.result(
        data,
        lambda c: c.print(
            f"{len(cloud)} contacts -> {len(belief.points)} points ({completer}) -> {out}"
        ),
    )


def eval_completion(
    dataset: Path = typer.Argument(..., help="Dataset directory from `tactilekit generate`."),
    completer: list[str] = typer.Option(
        [defaults.DEFAULT_COMPLETER],
        "--completer",
        "-c",
        help="Completer(s) to compare; repeat the option.",
    ),
    split: str = typer.Option("test", "--split", help="Dataset split."),
    limit: int = typer.Option(None, "--limit", help="Evaluate at most N samples."),
    points: int = typer.Option(2048, "--points", min=16),
    threshold_mm: float = typer.Option(5.0, "--threshold-mm", help="F-score distance, mm."),
    out: Path = typer.Option(None, "--out", "-o", help="Write results (JSON) here."),
    seed: Seed = 0,
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Chamfer and F-score per category and truncation level, and inference time."""
    from rich.progress import Progress

    from ..data import TactileDataset
    from ..evaluation import aggregate, evaluate_completer
    from ..plugins import create

    ui = UI(json=json_, quiet=quiet, debug=debug)
    ds = TactileDataset(dataset, split)
    results = {}
    with Progress(console=ui.err, transient=True, disable=quiet) as progress:
        for name in completer:
            model = create("completer", name)
            task = progress.add_task(name, total=min(limit or len(ds), len(ds)))
            rows = evaluate_completer(
                model,
                ds,
                n_points=points,
                threshold=threshold_mm / 1000.0,
                rng=rng_from_seed(seed),
                limit=limit,
                progress=lambda k, n, task=task: progress.update(task, completed=k),
            )
            results[name] = {
                "by_category": aggregate(rows, "category"),
                "by_truncation": aggregate(rows, "truncation"),
                "rows": rows,
            }
    data = {
        "dataset": str(dataset),
        "split": split,
        "threshold_mm": threshold_mm,
        "results": results,
    }
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data, indent=2))

    def render(console: Console) -> None:
        for by in ("by_category", "by_truncation"):
            groups = list(next(iter(results.values()))[by])
            table = Table(title=f"Chamfer (mm) / F-score@{threshold_mm:g} mm, {by[3:]}")
            table.add_column("completer")
            for g in groups:
                table.add_column(g, justify="right")
            for name, r in results.items():
                table.add_row(
                    name,
                    *(f"{r[by][g]['chamfer_mm']:.2f} / {r[by][g]['fscore']:.2f}" for g in groups),
                )
            console.print(table)
        for name, r in results.items():
            console.print(f"{name}: {r['by_category']['all']['time_s']:.3f} s per completion")

    ui.result(
        {k: v for k, v in data.items() if k != "results"}
        | {"results": {n: {k: v for k, v in r.items() if k != "rows"} for n, r in results.items()}},
        render,
    )


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit complete`` and ``eval-completion`` (built-ins, registered like a
    plugin's commands)."""
    from .common import handle_errors

    app.command("complete")(handle_errors(complete))
    app.command("eval-completion")(handle_errors(eval_completion))
