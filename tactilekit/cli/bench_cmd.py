"""``tactilekit benchmark`` and ``tactilekit report``: the paper's experiment."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from .. import defaults
from ..hookspecs import hookimpl
from .common import UI, Debug, Json, Quiet, Seed, handle_errors


def _split(value: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in value.split(",") if v.strip())


#: The options a --config file may set, each the name of a ``benchmark`` parameter.
CONFIG_KEYS = (
    "objects",
    "modes",
    "trials",
    "completer",
    "planner",
    "policies",
    "gripper",
    "max_interactions",
    "arm",
    "seed",
    "episode",
)


def _read_config(path: Path) -> dict[str, Any]:
    from ..errors import InputError

    try:
        opts = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read config {path}: {exc}") from None
    if not isinstance(opts, dict):
        raise InputError(f"config {path} must be a JSON object of options")
    unknown = sorted(set(opts) - set(CONFIG_KEYS))
    if unknown:
        raise InputError(
            f"config {path}: unknown option(s) {', '.join(unknown)};"
            f" known: {', '.join(CONFIG_KEYS)}"
        )
    return opts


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
    ctx: typer.Context,
    results: Path = typer.Option(
        Path("runs/benchmark/results.jsonl"),
        "--results",
        "-r",
        help="JSON-lines results store (appended, resumable).",
    ),
    objects: str = typer.Option("all", "--objects", help="Comma-separated, or 'all' (nine)."),
    modes: str = typer.Option(
        ",".join(defaults.PAPER_MODES),
        "--modes",
        help="Contact modes, comma-separated (see `tactilekit plugins list`).",
    ),
    trials: str = typer.Option("0,1,2,3,4", "--trials", help="Initial poses (0-4)."),
    completer: str = typer.Option(defaults.DEFAULT_COMPLETER, "--completer", "-c"),
    planner: str = typer.Option(defaults.DEFAULT_PLANNER, "--planner", "-p"),
    policies: str = typer.Option("coverage", "--policies", help="coverage and/or spread."),
    gripper: str = typer.Option(defaults.DEFAULT_GRIPPER, "--gripper", "-g"),
    max_interactions: int = typer.Option(20, "--max-interactions", min=1),
    arm: bool = typer.Option(defaults.ARM, "--arm/--floating"),
    config: Path = typer.Option(
        None,
        "--config",
        help="JSON file with any of these options; a flag given on the command line wins.",
    ),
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
    opts = _read_config(config) if config is not None else {}

    def pick(name: str, value: Any) -> Any:
        return _merged(ctx, opts, name, value)

    objects, trials = pick("objects", objects), pick("trials", trials)
    objs = list(object_names()) if objects == "all" else _split(str(objects))
    reg = get_registry()
    mode_list = [reg.get("contact_mode", m).name for m in _split(str(pick("modes", modes)))]
    try:
        trial_list = tuple(int(t) for t in _split(str(trials)))
    except ValueError:
        raise InputError(f"--trials must be integers, got {trials!r}") from None
    try:
        cfg = BenchConfig(
            objects=tuple(objs),
            modes=tuple(mode_list),
            trials=trial_list,
            completer=str(pick("completer", completer)),
            planner=str(pick("planner", planner)),
            policies=_split(str(pick("policies", policies))),
            gripper=str(pick("gripper", gripper)),
            seed=int(pick("seed", seed)),
            max_interactions=int(pick("max_interactions", max_interactions)),
            arm=bool(pick("arm", arm)),
            episode=dict(opts.get("episode", {})),
        )
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad benchmark option: {exc}") from None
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


@hookimpl
def tactilekit_register_commands(app: typer.Typer) -> None:
    """Built-in commands, registered like a plugin's."""
    app.command("benchmark")(handle_errors(benchmark))
    app.command("report")(handle_errors(report))
