"""``tactilekit train``: the spvd plugin's command to train its model (resumable).

It comes through the plugin's ``tactilekit_register_commands`` hook, so the command
line has it exactly when the spvd completer is installed and enabled.
"""

from __future__ import annotations

from pathlib import Path

import typer

from tactilekit import hookimpl
from tactilekit.cli.common import UI, Seed, command, local_path


def train(
    ui: UI,
    data: Path = typer.Option(
        Path("data/primitives"),
        "--data",
        "-d",
        parser=local_path,
        help="Dataset from `tactilekit generate` (or 'synthetic').",
    ),
    out: Path = typer.Option(
        Path("runs/spvd"), "--out", "-o", parser=local_path, help="Checkpoints and log."
    ),
    steps: int = typer.Option(None, "--steps", min=1, help="Optimiser steps (or --epochs)."),
    epochs: float = typer.Option(None, "--epochs", help="Passes over the training samples."),
    batch_size: int = typer.Option(8, "--batch-size", "-b", min=1),
    lr: float = typer.Option(5e-4, "--lr", help="Peak learning rate."),
    max_time_min: float = typer.Option(
        None, "--max-time-min", help="Stop (saving) after this many minutes."
    ),
    init: Path = typer.Option(
        None, "--init", parser=local_path, help="Fine-tune: start from this checkpoint's weights."
    ),
    t_max: int = typer.Option(
        None,
        "--t-max",
        min=0,
        help="Train on diffusion steps 0..T_MAX only (for sampling from a prior).",
    ),
    prior: str = typer.Option(
        None, "--prior", help="Prior completer written into the checkpoint's sampler."
    ),
    resume: bool = typer.Option(
        True, "--resume/--restart", help="Continue from OUT/last.safetensors if it is there."
    ),
    distill: Path = typer.Option(
        None,
        "--distill",
        parser=local_path,
        help="Teacher checkpoint (a noise-start one, e.g. spvd-noise's): train a student"
        " that lands in --distill-steps steps where the teacher's sampler lands.",
    ),
    distill_steps: int = typer.Option(
        3, "--distill-steps", min=1, help="The distilled student's sampler steps."
    ),
    tune_sampler: bool = typer.Option(
        False,
        "--tune-sampler",
        help="Fine-tune --init's own few-step sampler from noise on the Chamfer distance"
        " to the true surfaces (for a distilled checkpoint) instead of the denoising loss.",
    ),
    contact_weight: float = typer.Option(
        1.0,
        "--contact-weight",
        min=0.0,
        help="With --tune-sampler: weight of the contacts' distance to the sample.",
    ),
    density_weight: float = typer.Option(
        0.0,
        "--density-weight",
        min=0.0,
        help="With --tune-sampler: weight of a density-aware Chamfer term, which keeps"
        " the sample from piling its points onto the measured patches.",
    ),
    contact_relative: bool = typer.Option(
        False,
        "--contact-relative",
        help="With --tune-sampler: count a contact's distance to the sample only beyond"
        " the true surface's points' own distance to it.",
    ),
    transport_weight: float = typer.Option(
        0.0,
        "--transport-weight",
        min=0.0,
        help="With --tune-sampler: weight of a one-to-one matching (optimal transport)"
        " to the true surface, which piled points cannot satisfy.",
    ),
    seed: Seed = 0,
) -> None:
    """Train SPVD on a generated dataset, distill a checkpoint into fewer steps, or tune
    a few-step sampler on the true surfaces; rerun the same command to resume."""
    from tactilekit.cli.common import output_folder, positive, progress
    from tactilekit.errors import InputError

    # Checked before torch loads or a step runs: a typo found after an hour is an hour lost.
    for value, option in ((epochs, "--epochs"), (lr, "--lr"), (max_time_min, "--max-time-min")):
        positive(value, option)
    if str(data) != "synthetic":
        from tactilekit.data.dataset import read_manifest

        read_manifest(data)
    for ck, option in ((init, "--init checkpoint"), (distill, "--distill checkpoint")):
        if ck is not None:
            from tactilekit.fileio import input_file

            input_file(ck, option)
    if prior is not None and prior not in ("", "none"):
        from tactilekit.errors import UnknownNameError
        from tactilekit.plugins import get_registry

        try:
            entry = get_registry().get("completer", prior)
        except UnknownNameError as exc:
            raise InputError(f"--prior: {exc}") from None
        if entry.name == "spvd":
            raise InputError("--prior spvd: spvd cannot be its own prior")
    if distill is not None:  # a teacher that cannot be distilled is said before any work
        from .train import load_teacher

        load_teacher(str(distill), distill_steps, "cpu")
    from .train import TrainOptions, tune_only_options

    loss = TrainOptions(
        contact_weight=contact_weight,
        density_weight=density_weight,
        contact_relative=contact_relative,
        transport_weight=transport_weight,
    )
    given = ["--" + name.replace("_", "-") for name in tune_only_options(loss)]
    if given and not tune_sampler:  # else the loss a user asked for is silently not trained
        verb = "applies" if len(given) == 1 else "apply"
        raise InputError(f"{', '.join(given)} {verb} only to --tune-sampler's loss: add it")
    if tune_sampler:
        from .train import LAST

        if distill is not None:
            raise InputError("--tune-sampler and --distill are two objectives: choose one")
        if init is None and not (resume and (out / LAST).exists()):
            raise InputError("--tune-sampler tunes a checkpoint's sampler: give --init")
        if init is not None:
            from .train import noise_sampler

            noise_sampler(str(init), "--init checkpoint", "tune", "cpu")
    output_folder(out, "--out folder")

    from .train import train as run

    if steps is None and epochs is None:
        epochs = 20.0
    opts = TrainOptions(
        max_time=None if max_time_min is None else 60.0 * max_time_min,
        t_max=t_max,
        sampler_prior=prior,
        distill=None if distill is None else str(distill),
        distill_steps=distill_steps,
        tune_sampler=tune_sampler,
        contact_weight=contact_weight,
        density_weight=density_weight,
        contact_relative=contact_relative,
        transport_weight=transport_weight,
    )
    with progress(ui, "loss {task.fields[loss]}") as bar:
        task = bar.add_task("steps", total=None, loss="-")

        def on_step(d: dict) -> None:
            bar.update(
                task,
                completed=d.get("step", 0),
                total=d.get("total"),
                loss=f"{d['loss']:.4f}" if "loss" in d else "-",
            )

        result = run(
            str(data),
            out,
            steps=steps,
            epochs=epochs,
            batch_size=batch_size,
            lr=lr,
            seed=seed,
            resume=resume,
            progress=on_step,
            options=opts,
            init=init,
        )
    summary = {
        "step": result.step,
        "total_steps": result.total_steps,
        "finished": result.finished,
        "loss": result.loss,
        "val_loss": result.val_loss,
        "model": str(result.model_path),
        "last": str(result.last_path),
        "log": str(result.log_path),
        "elapsed_s": result.elapsed,
    }
    ui.result(
        summary,
        lambda c: c.print(
            f"step {result.step}/{result.total_steps} loss {result.loss:.4f}"
            + (f" val {result.val_loss:.4f}" if result.val_loss is not None else "")
            + f" -> {result.model_path}"
            + ("" if result.finished else " (stopped early; rerun to resume)")
        ),
    )


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    app.command("train")(command(train))
