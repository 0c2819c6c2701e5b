"""The registry: discovery, clashes, broken plugins, interface checks, disabling."""

import importlib.metadata as md
import types

import numpy as np
import pytest

from tactilekit import hookimpl, plugins
from tactilekit.errors import PluginError, UnknownNameError
from tactilekit.interfaces import Planner, PlanResult
from tactilekit.plugins import load_registry


class GoodPlanner(Planner):
    """A planner that never finds anything."""

    name = "good"

    def plan(self, problem):
        return PlanResult(None, "never")


class HalfPlanner(Planner):  # forgets plan()
    name = "half"


def plugin(**hooks):
    """A plugin object with the given hook implementations."""
    ns = types.SimpleNamespace()
    for name, fn in hooks.items():
        setattr(ns, name, hookimpl(fn))
    return ns


def registers(kind_hook, *calls):
    def hook(register):
        for args, kwargs in calls:
            register(*args, **kwargs)

    return plugin(**{kind_hook: hook})


PLANNERS = "tactilekit_register_planners"


def test_builtins_come_through_entry_points():
    reg = load_registry()
    entry = reg.get("planner", "ompl")
    assert entry.provider.distribution == "tactilekit"
    assert entry.provider.plugin == "planner_ompl"
    assert {"linear", "ompl"} <= set(reg.names("planner"))
    assert reg.broken == []


def test_register_and_create_with_alias():
    p = registers(PLANNERS, (("good", GoodPlanner), {"aliases": ("g",)}))
    reg = load_registry([("mine", p)], entry_points=False)
    assert isinstance(reg.create("planner", "g"), GoodPlanner)
    assert reg.get("planner", "good").description == "A planner that never finds anything."


def test_unknown_name_lists_available_with_hint():
    reg = load_registry()
    with pytest.raises(UnknownNameError) as exc:
        reg.get("planner", "omlp")
    msg = str(exc.value)
    assert "Did you mean 'ompl'" in msg and "linear" in msg
    assert exc.value.exit_code == 2


def test_duplicate_name_names_both_providers():
    a = registers(PLANNERS, (("good", GoodPlanner), {}))
    b = registers(PLANNERS, (("good", GoodPlanner), {}))
    reg = load_registry([("first", a), ("second", b)], entry_points=False)
    assert reg.get("planner", "good").provider.plugin == "first"
    [broken] = reg.broken
    assert "'first'" in broken.error and "'second'" in str(broken.provider)


def test_alias_clashing_with_a_name_is_refused():
    a = registers(PLANNERS, (("good", GoodPlanner), {}))
    b = registers(PLANNERS, (("other", GoodPlanner), {"aliases": ("good",)}))
    reg = load_registry([("a", a), ("b", b)], entry_points=False)
    assert "other" not in reg.names("planner")
    assert "clashes" in reg.broken[0].error


def test_class_missing_a_method_is_refused_at_registration():
    p = registers(PLANNERS, (("half", HalfPlanner), {}), (("good", GoodPlanner), {}))
    reg = load_registry([("p", p)], entry_points=False)
    assert reg.names("planner") == ["good"]
    assert "does not implement plan" in reg.broken[0].error


def test_class_of_the_wrong_kind_is_refused():
    p = registers("tactilekit_register_grippers", (("notagripper", GoodPlanner), {}))
    reg = load_registry([("p", p)], entry_points=False)
    assert reg.names("gripper") == []
    assert "does not subclass tactilekit.interfaces.Gripper" in reg.broken[0].error


def test_factory_returning_wrong_type_fails_on_create():
    p = registers(PLANNERS, (("fn", lambda: object()), {}))
    reg = load_registry([("p", p)], entry_points=False)
    with pytest.raises(PluginError, match=r"not a tactilekit\.interfaces\.Planner"):
        reg.create("planner", "fn")


def test_plugin_that_fails_to_import_is_reported_others_work(monkeypatch):
    bad = md.EntryPoint(name="bad", value="no_such_module_for_tactilekit", group="tactilekit")
    real = plugins._entry_points()
    monkeypatch.setattr(plugins, "_entry_points", lambda: [bad, *real])
    reg = load_registry()
    assert "ompl" in reg.names("planner")
    [broken] = reg.broken
    assert broken.provider.plugin == "bad"
    assert "ModuleNotFoundError" in broken.error


def test_hook_raising_is_contained():
    def boom(register):
        raise RuntimeError("kaput")

    ok = registers(PLANNERS, (("good", GoodPlanner), {}))
    reg = load_registry([("boom", plugin(**{PLANNERS: boom})), ("ok", ok)], entry_points=False)
    assert reg.names("planner") == ["good"]
    assert "RuntimeError: kaput" in reg.broken[0].error


def test_misspelt_hook_is_reported():
    p = plugin(tactilekit_register_planner=lambda register: None)
    reg = load_registry([("typo", p)], entry_points=False)
    assert "unknown hook 'tactilekit_register_planner'" in reg.broken[0].error


def test_hook_with_wrong_argument_name_is_reported():
    p = plugin(**{PLANNERS: lambda registrar: None})
    reg = load_registry([("wrongarg", p)], entry_points=False)
    assert reg.broken and reg.broken[0].provider.plugin == "wrongarg"


def test_disable_plugins_env_blocks_plugin_and_names(monkeypatch):
    monkeypatch.setenv(plugins.DISABLE_ENV, "planner_ompl")
    assert "ompl" not in load_registry().names("planner")
    monkeypatch.setenv(plugins.DISABLE_ENV, "planner:linear, other")
    names = load_registry().names("planner")
    assert "linear" not in names and "ompl" in names


def test_get_registry_is_cached_and_warns_for_broken(monkeypatch):
    bad = md.EntryPoint(name="bad", value="no_such_module_for_tactilekit", group="tactilekit")
    monkeypatch.setattr(plugins, "_entry_points", lambda: [bad])
    with pytest.warns(UserWarning, match="'bad' is broken"):
        reg = plugins.get_registry()
    assert plugins.get_registry() is reg


def test_every_hookspec_is_documented():
    from tactilekit import hookspecs

    specs = [n for n in dir(hookspecs) if n.startswith("tactilekit_")]
    assert len(specs) == 5
    for name in specs:
        doc = getattr(hookspecs, name).__doc__
        assert doc and ("register(" in doc or "app" in doc), name


@pytest.mark.parametrize("kind", list(plugins.KINDS))
def test_each_kind_registers_through_its_hook(kind):
    from tactilekit.interfaces import INTERFACES

    iface = INTERFACES[kind]
    body = {m: (lambda self, *a, **k: None) for m in iface.__abstractmethods__}
    impl = type(f"Some{iface.__name__}", (iface,), body)
    reg = load_registry(
        [("p", registers(plugins.KINDS[kind][0], (("x", impl), {})))], entry_points=False
    )
    assert isinstance(reg.create(kind, "x"), iface)
    assert reg.broken == []


def test_unknown_kind():
    with pytest.raises(UnknownNameError, match="plugin kind"):
        load_registry(entry_points=False).get("grip", "x")


def test_as_dict_is_json_ready():
    import json

    entry = load_registry().get("planner", "linear")
    d = json.loads(json.dumps(entry.as_dict()))
    assert d["kind"] == "planner" and d["distribution"] == "tactilekit"
    assert np.isscalar(d["version"])
