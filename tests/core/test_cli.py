"""The command line: version, plugins list, exit codes, one-line errors, plugin commands."""

import json
import types

import pytest
from typer.testing import CliRunner

from tactilekit import __version__, hookimpl, plugins
from tactilekit.cli import build_app, main


@pytest.fixture
def run():
    runner = CliRunner()

    def invoke(*args):
        return runner.invoke(build_app(), list(args))

    return invoke


def test_version(run):
    res = run("--version")
    assert res.exit_code == 0 and res.stdout.strip() == f"tactilekit {__version__}"


def test_plugins_list_table_and_json(run):
    res = run("plugins", "list")
    assert res.exit_code == 0
    assert "ompl" in res.stdout and "tactilekit" in res.stdout
    data = json.loads(run("plugins", "list", "--json").stdout)
    names = {(p["kind"], p["name"]) for p in data["plugins"]}
    assert ("planner", "ompl") in names and ("planner", "linear") in names
    assert data["broken"] == []
    assert all(p["distribution"] == "tactilekit" for p in data["plugins"] if p["name"] == "ompl")


def test_plugins_list_kind_filter_and_bad_kind(run):
    data = json.loads(run("plugins", "list", "--kind", "planner", "--json").stdout)
    assert {p["kind"] for p in data["plugins"]} == {"planner"}
    res = run("plugins", "list", "--kind", "grip")
    assert res.exit_code == 2
    assert res.stderr.count("\n") == 1 and "unknown plugin kind 'grip'" in res.stderr
    assert "Traceback" not in res.stderr


def test_broken_plugin_shown_in_list(run, monkeypatch):
    import importlib.metadata as md

    bad = md.EntryPoint(name="bad", value="no_such_module_for_tactilekit", group="tactilekit")
    real = plugins._entry_points()
    monkeypatch.setattr(plugins, "_entry_points", lambda: [bad, *real])
    with pytest.warns(UserWarning):
        res = run("plugins", "list", "--json")
    data = json.loads(res.stdout)
    assert data["broken"][0]["plugin"] == "bad"
    assert "ModuleNotFoundError" in data["broken"][0]["error"]


def test_usage_error_exit_2(run):
    res = run("plugins", "lst")
    assert res.exit_code == 2


def test_main_returns_exit_code(capsys):
    assert main(["--version"]) == 0
    assert main(["plugins", "list", "--kind", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown plugin kind" in err


def test_plugin_commands_added_and_clashes_refused(monkeypatch):
    def tactilekit_register_commands(app):
        @app.command("hello")
        def hello():
            print("hi from a plugin")

        @app.command("plugins")  # taken by tactilekit itself
        def clash():
            print("should never run")

    p = types.SimpleNamespace(tactilekit_register_commands=hookimpl(tactilekit_register_commands))
    reg = plugins.load_registry([("cmds", p)])
    monkeypatch.setattr(plugins, "_REGISTRY", reg)
    with pytest.warns(UserWarning, match="command 'plugins' refused"):
        app = build_app()
    runner = CliRunner()
    assert runner.invoke(app, ["hello"]).stdout.strip() == "hi from a plugin"
    assert "ompl" in runner.invoke(app, ["plugins", "list"]).stdout


def test_internal_error_is_one_line_without_debug(monkeypatch, run):
    def explode():
        raise RuntimeError("something deep")

    monkeypatch.setattr("tactilekit.cli.plugins_cmd.get_registry", explode)
    res = run("plugins", "list")
    assert res.exit_code == 1
    assert "RuntimeError: something deep" in res.stderr and "Traceback" not in res.stderr
    res = run("plugins", "list", "--debug")
    assert res.exit_code == 1 and "Traceback" in res.stderr


def test_keyboard_interrupt_exit_130(monkeypatch, run):
    def interrupt():
        raise KeyboardInterrupt

    monkeypatch.setattr("tactilekit.cli.plugins_cmd.get_registry", interrupt)
    assert run("plugins", "list").exit_code == 130


def _plugin(**hooks):
    return types.SimpleNamespace(**{k: hookimpl(v) for k, v in hooks.items()})


def test_plugins_list_shows_each_broken_plugin_with_its_reason_and_exits_0(monkeypatch):
    from tactilekit.interfaces import Planner, PlanResult

    class Ompl(Planner):
        name = "ompl"  # the built-in's name

        def plan(self, problem):
            return PlanResult(None, "never")

    def boom(register):
        raise RuntimeError("kaput")

    future = _plugin(tactilekit_register_planners=lambda register: None)
    future.TACTILEKIT_PLUGIN_API = "2.0"
    extra = [
        ("clash", _plugin(tactilekit_register_planners=lambda register: register(Ompl))),
        ("future", future),
        ("raises", _plugin(tactilekit_register_planners=boom)),
    ]
    monkeypatch.setattr(plugins, "_REGISTRY", plugins.load_registry(extra))
    runner = CliRunner()
    res = runner.invoke(build_app(), ["plugins", "list", "--json"])
    assert res.exit_code == 0
    data = json.loads(res.stdout)
    errors = {b["plugin"]: b["error"] for b in data["broken"]}
    assert "clashes with 'ompl' from plugin 'planner_ompl' (tactilekit" in errors["clash"]
    assert "plugin API 2.0" in errors["future"]
    assert "RuntimeError: kaput" in errors["raises"]
    assert data["plugin_api"] == plugins.PLUGIN_API
    ompl = [p for p in data["plugins"] if p["name"] == "ompl"]
    assert [p["distribution"] for p in ompl] == ["tactilekit"]
    table = runner.invoke(build_app(), ["plugins", "list"])
    assert table.exit_code == 0
    assert "broken: plugin 'future'" in table.stdout and "kaput" in table.stdout


def test_a_commands_hook_that_raises_is_listed_and_the_cli_works(monkeypatch):
    def tactilekit_register_commands(app):
        raise RuntimeError("no commands today")

    p = _plugin(tactilekit_register_commands=tactilekit_register_commands)
    monkeypatch.setattr(plugins, "_REGISTRY", plugins.load_registry([("cmds", p)]))
    with pytest.warns(UserWarning, match="no commands today"):
        app = build_app()
    res = CliRunner().invoke(app, ["plugins", "list", "--json"])
    assert res.exit_code == 0
    [broken] = json.loads(res.stdout)["broken"]
    assert broken["plugin"] == "cmds" and "no commands today" in broken["error"]


def test_train_comes_from_the_spvd_plugin(monkeypatch):
    runner = CliRunner()
    assert runner.invoke(build_app(), ["train", "--help"]).exit_code == 0
    monkeypatch.setattr(plugins, "_REGISTRY", plugins.load_registry(disabled=["completer_spvd"]))
    res = runner.invoke(build_app(), ["train", "--help"])
    assert res.exit_code == 2 and "train" in res.stderr


def test_a_disabled_name_says_so_and_exits_2(monkeypatch):
    monkeypatch.setenv(plugins.DISABLE_ENV, "rolling")
    monkeypatch.setattr(plugins, "_REGISTRY", None)
    args = ["touch", "--mode", "rolling", "--object", "ball-small"]
    res = CliRunner().invoke(build_app(), args)
    assert res.exit_code == 2
    assert "contact mode 'rolling' is disabled by TACTILEKIT_DISABLE_PLUGINS" in res.stderr
    assert "Traceback" not in res.stderr


def test_one_default_each_for_convergence_and_the_arm():
    import inspect

    from tactilekit import defaults
    from tactilekit.bench.runner import BenchConfig
    from tactilekit.cli import bench_cmd, explore_cmd
    from tactilekit.explore.convergence import Convergence
    from tactilekit.explore.episode import ExploreConfig

    assert ExploreConfig().convergence_threshold == Convergence().threshold
    assert Convergence().threshold == defaults.CONVERGENCE_THRESHOLD
    arms = {
        ExploreConfig().arm,
        BenchConfig(objects=()).arm,
        inspect.signature(explore_cmd.explore).parameters["arm"].default.default,
        inspect.signature(bench_cmd.benchmark).parameters["arm"].default.default,
    }
    assert arms == {defaults.ARM}
