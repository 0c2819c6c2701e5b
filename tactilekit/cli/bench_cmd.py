"""``tactilekit benchmark`` and ``tactilekit report``: the paper's experiment."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from .common import UI, Debug, Json, Quiet, Seed


def _split(value: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in value.split(",") if v.strip())


def benchmark(
    results: Path = typer.Option(
        Path("runs/benchmark/results.jsonl"),
        "--results",
        "-r",
        help="JSON-lines results store (appended, resumable).",
    ),
    objects: str = typer.Option("all", "--objects", help="Comma-separated, or 'all' (nine)."),
    modes: str = typer.Option(
        "grasp,grazing,rolling",
        "--modes",
        help="Contact modes, comma-separated; 'adaptive' allowed.",
    ),
    trials: str = typer.Option("0,1,2,3,4", "--trials", help="Initial poses (0-4)."),
    completer: str = typer.Option("spvd", "--completer", "-c"),
    planner: str = typer.Option("ompl", "--planner", "-p"),
    policies: str = typer.Option("coverage", "--policies", help="coverage and/or spread."),
    gripper: str = typer.Option("inspire", "--gripper", "-g"),
    max_interactions: int = typer.Option(20, "--max-interactions", min=1),
    arm: bool = typer.Option(True, "--arm/--floating"),
    config: Path = typer.Option(None, "--config", help="JSON file with any of these options."),
    workers: int = typer.Option(1, "--workers", "-j", min=1, help="Local processes."),
    executor: str = typer.Option("local", "--executor", help="local or ray."),
    address: str = typer.Option(None, "--address", help="Ray cluster address."),
    seed: Seed = 0,
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Run objects x modes x initial poses (135 trials by default); resumes where it stopped."""
    from ..bench.runner import BenchConfig, run_benchmark
    from ..errors import InputError
    from ..geometry.catalogue import object_names
    from ..plugins import get_registry

    ui = UI(json=json_, quiet=quiet, debug=debug)
    opts = {}
    if config is not None:
        try:
            opts = json.loads(config.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"cannot read config {config}: {exc}") from None
    objs = opts.get("objects") or (list(object_names()) if objects == "all" else _split(objects))
    reg = get_registry()
    mode_list = [
        m if m == "adaptive" else reg.get("contact_mode", m).name
        for m in (opts.get("modes") or _split(modes))
    ]
    try:
        trial_list = tuple(int(t) for t in (opts.get("trials") or _split(trials)))
    except ValueError:
        raise InputError(f"--trials must be integers, got {trials!r}") from None
    cfg = BenchConfig(
        objects=tuple(objs),
        modes=tuple(mode_list),
        trials=trial_list,
        completer=opts.get("completer", completer),
        planner=opts.get("planner", planner),
        policies=tuple(opts.get("policies") or _split(policies)),
        gripper=opts.get("gripper", gripper),
        seed=int(opts.get("seed", seed)),
        max_interactions=int(opts.get("max_interactions", max_interactions)),
        arm=bool(opts.get("arm", arm)),
        episode=opts.get("episode", {}),
    )
    n = len(cfg.trial_list())
    ui.log(f"{n} trials -> {results} ({executor}, {workers} worker(s)); Ctrl-C keeps results")

    def progress(line: dict, done: int, total: int) -> None:
        t = line["trial"]
        what = (
            f"{line['interactions']} interactions, chamfer {line['final_chamfer_mm']:.1f} mm"
            if line["status"] == "ok" and line.get("final_chamfer_mm") is not None
            else line.get("error", line["status"])
        )
        ui.log(f"[{done}/{total}] {t['object']} {t['mode']} trial {t['trial']}: {what}")

    counts = run_benchmark(
        results, cfg, workers=workers, executor=executor, address=address, on_result=progress
    )
    data = {"results": str(results), **counts}
    ui.result(
        data,
        lambda c: c.print(
            f"{counts['done']}/{counts['trials']} trials done ({counts['failed']} failed this run)"
            f" -> {results}; `tactilekit report {results}` for the tables"
        ),
    )
    if counts["failed"]:
        raise typer.Exit(1)


def report(
    results: Path = typer.Argument(..., help="Results store written by `tactilekit benchmark`."),
    out: Path = typer.Option(None, "--out", "-o", help="Directory (default: beside RESULTS)."),
    json_: Json = False,
    quiet: Quiet = False,
    debug: Debug = False,
) -> None:
    """Table I (markdown), Fig. 6 (a)-(d) PNGs and the headline numbers beside the paper's."""
    from ..bench.report import report as make_report
    from ..errors import InputError

    ui = UI(json=json_, quiet=quiet, debug=debug)
    if not results.is_file():
        raise InputError(f"no such results file: {results}")
    data = make_report(results, out or results.parent / "report")
    if data["corrupt_lines"]:
        ui.log(f"skipped {len(data['corrupt_lines'])} corrupt line(s): {data['corrupt_lines']}")

    def render(console: Console) -> None:
        console.print(data["table"])
        h = data["headline"]
        console.print(
            f"fewer interactions: {h['fewer_interactions_pct']} % (paper 34 %),"
            f" accuracy improvement: {h['accuracy_improvement_pct']} % (paper 55 %)"
        )
        console.print(f"-> {data['report']}, {len(data['figures'])} figures")

    ui.result(data, render)
