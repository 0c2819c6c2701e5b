"""``tactilekit benchmark`` and ``tactilekit report``: the paper's experiment."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from .. import defaults
from ..bench.config import CONFIG_KEYS  # noqa: F401  (its old home; kept for callers)
from ..bench.report import format_pct as _pct
from ..hookspecs import hookimpl
from .common import (
    N_TRIALS,
    UI,
    Completer,
    Gripper,
    Planner,
    Seed,
    Sensor,
    Workers,
    command,
    contact_modes,
    integers,
    local_path,
    names,
    worker_processes,
)


def _merged(ctx: typer.Context, config: dict[str, Any], name: str, value: Any) -> Any:
    """A flag given on the command line, else the config file's value, else the default."""
    source = ctx.get_parameter_source(name)
    given = source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")
    if given or name not in config:
        return value
    got = config[name]
    # A list in the file and a comma-separated string on the command line are the same.
    return ",".join(str(v) for v in got) if isinstance(got, list) else got


def benchmark(
    ui: UI,
    ctx: typer.Context,
    results: Path = typer.Option(
        Path("runs/benchmark/results.jsonl"),
        "--results",
        "-r",
        parser=local_path,
        help="JSON-lines results store (appended, resumable).",
    ),
    objects: str = typer.Option("all", "--objects", help="Comma-separated, or 'all' (nine)."),
    modes: str = typer.Option(
        ",".join(defaults.PAPER_MODES),
        "--modes",
        help="Contact modes, comma-separated (see `tactilekit plugins list`).",
    ),
    trials: str = typer.Option("0,1,2,3,4", "--trials", help="Initial poses (0-4)."),
    completer: Completer = defaults.DEFAULT_COMPLETER,
    planner: Planner = defaults.DEFAULT_PLANNER,
    policies: str = typer.Option("coverage", "--policies", help="coverage and/or spread."),
    gripper: Gripper = defaults.DEFAULT_GRIPPER,
    max_interactions: int = typer.Option(20, "--max-interactions", min=1),
    arm: bool = typer.Option(defaults.ARM, "--arm/--floating"),
    config: Path = typer.Option(
        None,
        "--config",
        parser=local_path,
        help="JSON file with any of these options; a flag given on the command line wins.",
    ),
    workers: Workers = 1,
    executor: str = typer.Option("local", "--executor", help="local or ray."),
    address: str = typer.Option(None, "--address", help="Ray cluster address."),
    seed: Seed = 0,
    sensor: Sensor = defaults.DEFAULT_SENSOR,
) -> None:
    """Run objects x modes x initial poses (135 trials by default); resumes where it stopped."""
    from ..bench import runner
    from ..bench.config import read_config
    from ..bench.store import check_store
    from ..errors import InputError
    from ..geometry.catalogue import check_object, object_names
    from ..plugins import get_registry

    # Every option is checked here, before the first trial runs: a mistake found after
    # hours of trials (or inside a worker) costs the run.
    opts = read_config(config) if config is not None else {}
    n_workers = worker_processes(ui, workers)
    if executor not in ("local", "ray"):
        raise InputError(f"--executor must be 'local' or 'ray', got {executor!r}")

    def pick(name: str, value: Any) -> Any:
        return _merged(ctx, opts, name, value)

    def said(name: str) -> str:
        """How an error names the option: the flag, or the config key it came from."""
        if _merged(ctx, opts, name, None) is None:
            return "--" + name.replace("_", "-")
        return f"config {config}: {name}"

    objects = pick("objects", objects)
    objs = tuple(object_names()) if objects == "all" else names(objects, said("objects"))
    for o in objs:
        check_object(o)
    gripper = str(pick("gripper", gripper))
    mode_list = contact_modes(names(pick("modes", modes), said("modes")), gripper)
    policy_list = names(pick("policies", policies), said("policies"))
    for p in policy_list:
        if p not in ("coverage", "spread"):
            raise InputError(f"{said('policies')} must be coverage and/or spread, got {p!r}")
    reg = get_registry()
    completer, planner = str(pick("completer", completer)), str(pick("planner", planner))
    reg.get("completer", completer)
    reg.get("planner", planner)
    check_store(results)  # outputs last: a bad option leaves no folder behind
    from ..sensor_model import SensorModel

    sensor_spec = pick("sensor", sensor)
    try:
        SensorModel.resolve(sensor_spec)
    except InputError as exc:
        raise InputError(f"{said('sensor')}: {exc}") from None
    cfg = runner.BenchConfig(
        objects=objs,
        modes=mode_list,
        trials=integers(pick("trials", trials), said("trials"), 0, N_TRIALS - 1),
        completer=completer,
        planner=planner,
        policies=policy_list,
        gripper=gripper,
        seed=int(pick("seed", seed)),
        max_interactions=int(pick("max_interactions", max_interactions)),
        arm=bool(pick("arm", arm)),
        episode=dict(opts.get("episode", {})),
        sensor=sensor_spec,
    )
    n = len(cfg.trial_list())
    ui.log(f"{n} trials -> {results} ({executor}, {n_workers} worker(s)); Ctrl-C keeps results")

    def on_result(line: dict, done: int, total: int) -> None:
        t = line["trial"]
        what = (
            f"{line['interactions']} interactions, chamfer {line['final_chamfer_mm']:.1f} mm"
            if line["status"] == "ok" and line.get("final_chamfer_mm") is not None
            else line.get("error", line["status"])
        )
        ui.log(f"[{done}/{total}] {t['object']} {t['mode']} trial {t['trial']}: {what}")

    counts = runner.run_benchmark(
        results, cfg, workers=n_workers, executor=executor, address=address, on_result=on_result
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
    ui: UI,
    results: Path = typer.Argument(
        ..., parser=local_path, help="Results store written by `tactilekit benchmark`."
    ),
    out: Path = typer.Option(
        None, "--out", "-o", parser=local_path, help="Directory (default: beside RESULTS)."
    ),
) -> None:
    """Table I (markdown), Fig. 6 (a)-(d) PNGs and the headline numbers beside the paper's."""
    from ..bench.report import report as make_report
    from ..bench.store import MAX_STORE_BYTES
    from ..fileio import input_file

    input_file(results, "results file", MAX_STORE_BYTES)
    data = make_report(results, out or results.parent / "report")
    if data["corrupt_lines"]:
        ui.log(f"skipped {len(data['corrupt_lines'])} corrupt line(s): {data['corrupt_lines']}")

    def render(console: Console) -> None:
        console.print(data["table"], markup=False, highlight=False)
        h = data["headline"]
        console.print(
            # The paper's 34 % and 55 % are GR / dynamic - 1; the other formula is shown
            # beside it, labelled, never in its place.
            f"fewer interactions (GR/x - 1): {_pct(h['fewer_interactions_paper_pct'])}"
            f" (paper 34 %; 1 - x/GR: {_pct(h['fewer_interactions_pct'])}),"
            f" accuracy improvement (GR/x - 1): {_pct(h['accuracy_improvement_paper_pct'])}"
            f" (paper 55 %; 1 - x/GR: {_pct(h['accuracy_improvement_pct'])})",
            markup=False,
            highlight=False,
        )
        console.print(f"-> {data['report']}, {len(data['figures'])} figures", markup=False)

    ui.result(data, render)


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """Built-in commands, registered like a plugin's."""
    app.command("benchmark")(command(benchmark))
    app.command("report")(command(report))
