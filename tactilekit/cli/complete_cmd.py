"""``tactilekit complete`` and ``tactilekit eval-completion``."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from .. import defaults
from ..hookspecs import hookimpl
from .common import (
    MAX_POINTS,
    MAX_SAMPLES,
    UI,
    Completer,
    Points,
    Seed,
    command,
    local_path,
    output_path,
    positive,
    rng_from_seed,
)


def complete(
    ui: UI,
    input: Path = typer.Argument(
        ..., parser=local_path, help="Tactile cloud: PLY (x y z, optional nx ny nz) or NPZ."
    ),
    out: Path = typer.Option(
        Path("pred.ply"), "--out", "-o", parser=local_path, help="Output .ply or .npz."
    ),
    completer: Completer = defaults.DEFAULT_COMPLETER,
    points: Points = 2048,
    samples: int = typer.Option(
        1, "--samples", min=1, max=MAX_SAMPLES, help="Samples drawn in one batch."
    ),
    seed: Seed = 0,
    mesh: Path | None = typer.Option(
        None,
        "--mesh",
        parser=local_path,
        help="Also write a watertight surface mesh of the result: .ply or .obj.",
    ),
    sampler: str | None = typer.Option(
        None,
        "--sampler",
        help="spvd: start from 'noise' (the paper's sampler) or from the 'prior' fit"
        " (SDEdit); default: the checkpoint's choice.",
    ),
    steps: int | None = typer.Option(
        None, "--steps", min=1, max=1000, help="spvd: denoising steps (network calls)."
    ),
    guidance: float | None = typer.Option(
        None,
        "--guidance",
        min=0.0,
        max=10.0,
        help="spvd: classifier-free guidance scale (1 = off; needs a model trained with"
        " condition dropout).",
    ),
    solver: str | None = typer.Option(
        None, "--solver", help="spvd: 'dpm++2m' (default) or 'ddim'."
    ),
    contact_sigma: float | None = typer.Option(
        None,
        "--contact-sigma",
        min=0.0,
        max=10.0,
        help="spvd: falloff of the pull that makes the surface pass through the contacts,"
        " in units of the contacts' RMS radius (0 = off; default: the checkpoint's, 0.2 for"
        " spvd, 0.5 for spvd-noise).",
    ),
    pool: int | None = typer.Option(
        None,
        "--pool",
        min=1,
        max=16,
        help="spvd: pool the points of this many diffusion samples into each output"
        " (covers where they disagree; costs as many samples; default 1).",
    ),
) -> None:
    """Complete a sparse tactile cloud into a dense shape (normals estimated if missing).

    The output cloud has a normal per point (the completer's, else estimated).
    """
    import numpy as np

    from ..cloud_io import CLOUD_SUFFIXES, read_cloud, write_cloud
    from ..completion import checked_cloud
    from ..errors import InputError
    from ..plugins import create, get_registry

    # Everything the user gave is checked before the model loads or runs.
    entry = get_registry().get("completer", completer)
    sampling = {
        k: v
        for k, v in dict(
            sampler=sampler,
            steps=steps,
            guidance=guidance,
            solver=solver,
            contact_sigma=contact_sigma,
            pool=pool,
        ).items()
        if v is not None
    }
    # spvd's options, for any completer that takes them (spvd, spvd-noise, a plugin's)
    taken = set(inspect.signature(entry.factory).parameters)
    if sampling and not set(sampling) <= taken:
        flags = ", ".join("--" + k.replace("_", "-") for k in sampling)
        raise InputError(f"{flags}: sampler options of the spvd completer, not of {completer!r}")
    if sampler is not None and sampler not in ("noise", "prior"):
        raise InputError(f"--sampler {sampler}: use 'noise' or 'prior'")
    if solver is not None and solver not in ("ddim", "dpm++2m"):
        raise InputError(f"--solver {solver}: use 'dpm++2m' or 'ddim'")
    drawn = samples * (pool or 1)
    if drawn > MAX_SAMPLES:
        raise InputError(
            f"--samples {samples} x --pool {pool} is {drawn} diffusion samples; at most"
            f" {MAX_SAMPLES} in one batch"
        )
    if points * drawn > MAX_POINTS * 8:
        raise InputError(
            f"--points {points} x --samples {samples} x --pool {pool or 1} is more than"
            f" {MAX_POINTS * 8} points in one batch; draw fewer samples or points"
        )
    if out.suffix.lower() not in CLOUD_SUFFIXES:
        raise InputError(f"--out {out}: unsupported point-cloud format; use .ply or .npz")
    cloud = read_cloud(input)
    try:  # too few points, NaN, wrong units: said before the model loads, naming the file
        checked_cloud(cloud)
    except InputError as exc:
        raise InputError(f"{input}: {exc}") from None
    samples_out = out.with_suffix(".samples.npz")
    output_path(out, "--out", inputs=[input])
    if mesh is not None:
        from ..export import MESH_SUFFIXES

        if mesh.suffix.lower() not in MESH_SUFFIXES:
            raise InputError(f"--mesh {mesh}: unsupported mesh format; use .ply or .obj")
        output_path(mesh, "--mesh", inputs=[input, out])
    if samples > 1:
        output_path(samples_out, "samples file", inputs=[input])
    model = create("completer", completer, **sampling)
    belief = model.complete(cloud, n_points=points, n_samples=samples, rng=rng_from_seed(seed))
    from ..export import belief_normals

    write_cloud(out, belief.points, belief_normals(belief))
    if belief.samples is not None:
        from ..fileio import atomic_write

        with atomic_write(samples_out) as f:
            np.savez(f, samples=belief.samples)
    mesh_data = {}
    if mesh is not None:
        from ..export import belief_mesh, write_mesh

        surface = belief_mesh(belief.points, belief_normals(belief))
        write_mesh(mesh, surface)
        mesh_data = {"mesh": str(mesh), "mesh_faces": len(surface.faces)}
    data = {
        "input_points": len(cloud),
        "output_points": len(belief.points),
        "samples": samples,
        "completer": completer,
        "time_s": belief.info["time_s"],
        **{
            k: belief.info[k]
            for k in ("prior", "steps", "solver", "guidance", "contact_sigma", "pool")
            if k in belief.info
        },
        "out": str(out),
        **mesh_data,
    }
    ui.result(
        data,
        lambda c: c.print(
            f"{len(cloud)} contacts -> {len(belief.points)} points ({completer}) -> {out}"
            + (f", mesh -> {mesh}" if mesh is not None else "")
        ),
    )


def eval_completion(
    ui: UI,
    dataset: Path | None = typer.Argument(
        None,
        parser=local_path,
        help="Dataset directory from `tactilekit generate` (with --heldout: where the"
        " held-out set is kept, built there if missing).",
    ),
    heldout: bool = typer.Option(
        False,
        "--heldout",
        help="Evaluate on pybullet_data's held-out models (duck, bunny, teddy, mug, torus,"
        " ...), touched as the training data were; built once (a few minutes on one"
        " core) into DATASET or ~/.cache/tactilekit/heldout.",
    ),
    completer: list[str] = typer.Option(
        [defaults.DEFAULT_COMPLETER],
        "--completer",
        "-c",
        help="Completer(s) to compare; repeat the option.",
    ),
    split: str = typer.Option("test", "--split", help="Dataset split."),
    limit: int = typer.Option(None, "--limit", min=1, help="Evaluate at most N samples."),
    points: Points = 2048,
    threshold_mm: float = typer.Option(5.0, "--threshold-mm", help="F-score distance, mm."),
    out: Path = typer.Option(
        None, "--out", "-o", parser=local_path, help="Write results (JSON) here."
    ),
    seed: Seed = 0,
) -> None:
    """Chamfer and F-score per category (a broad dataset's families, the held-out
    models) and truncation level, and inference time.

    A sample no completer can take (too few distinct contacts) is skipped with a
    one-line reason and counted, not allowed to end the evaluation.
    """
    from ..data import TactileDataset
    from ..errors import InputError
    from ..evaluation import aggregate, ensure_heldout, evaluate_completer
    from ..fileio import atomic_write
    from ..plugins import create, get_registry

    positive(threshold_mm, "--threshold-mm")
    for name in completer:
        get_registry().get("completer", name)
    if out is not None:
        output_path(out, "--out")
    if heldout:
        split = "test"  # the held-out set is all test
        dataset = ensure_heldout(dataset, log=ui.log)
    elif dataset is None:
        raise InputError("give a dataset directory, or --heldout for the held-out models")
    ds = TactileDataset(dataset, split)
    if len(ds) == 0:
        raise InputError(f"dataset {dataset} has no samples in split {split!r}")
    from .common import steps as progress_steps  # `complete` has a --steps option

    results, skipped = {}, {}
    per_completer = min(limit or len(ds), len(ds))
    with progress_steps(ui, per_completer * len(completer), "sample", plain_every=10.0) as bar:
        for name in completer:
            bar.status(f"loading {name}")
            model = create("completer", name)
            bar.status(f"{name}: sample 1")
            skips: list[dict] = []
            rows = evaluate_completer(
                model,
                ds,
                n_points=points,
                threshold=threshold_mm / 1000.0,
                rng=rng_from_seed(seed),
                limit=limit,
                progress=lambda k, n, name=name: bar.step(figures=name),
                skipped=skips,
            )
            for s in skips:
                ui.log(
                    f"skipped {name} on record {s['record']} truncation {s['truncation']:g}:"
                    f" {s['reason']}"
                )
            skipped[name] = len(skips)
            if not rows:
                raise InputError(f"{name}: every sample of {dataset} ({split}) was skipped")
            results[name] = {
                "by_category": aggregate(rows, "category"),
                "by_truncation": aggregate(rows, "truncation"),
                "rows": rows,
                "skipped": skips,
            }
    data = {
        "dataset": str(dataset),
        "preset": ds.manifest["config"].get("preset", "paper"),
        "split": split,
        "threshold_mm": threshold_mm,
        "skipped": skipped,
        "results": results,
    }
    if out:
        with atomic_write(out) as f:
            f.write(json.dumps(data, indent=2).encode())

    def render(console: Console) -> None:
        for by in ("by_category", "by_truncation"):
            groups = list(next(iter(results.values()))[by])
            what = by[3:] if by != "by_category" or data["preset"] == "paper" else "family"
            table = Table(title=f"Chamfer (mm) / F-score@{threshold_mm:g} mm, {what}")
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
            console.print(
                f"{name}: {r['by_category']['all']['time_s']:.3f} s per completion"
                + (f", {skipped[name]} sample(s) skipped" if skipped[name] else "")
            )

    ui.result(
        {k: v for k, v in data.items() if k != "results"}
        | {"results": {n: {k: v for k, v in r.items() if k != "rows"} for n, r in results.items()}},
        render,
    )


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """``tactilekit complete`` and ``eval-completion`` (built-ins, registered like a
    plugin's commands)."""
    app.command("complete")(command(complete))
    app.command("eval-completion")(command(eval_completion))
