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
