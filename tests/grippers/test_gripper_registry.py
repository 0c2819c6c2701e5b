"""Both built-in grippers are found through the entry points, like third-party ones."""

from __future__ import annotations

from tactilekit_plugins.grippers.inspire import InspireHand
from tactilekit_plugins.grippers.parallel_jaw import ParallelJaw

from tactilekit.plugins import load_registry


def test_grippers_are_registered_through_entry_points():
    registry = load_registry()
    assert {"inspire", "parallel-jaw"} <= set(registry.names("gripper"))
    assert not [b for b in registry.broken if b.provider.plugin.startswith("gripper_")]
    inspire = registry.get("gripper", "inspire")
    assert inspire.provider.plugin == "gripper_inspire"
    assert inspire.provider.distribution == "tactilekit"
    assert registry.get("gripper", "parallel-jaw").provider.plugin == "gripper_parallel_jaw"
    assert isinstance(registry.create("gripper", "inspire"), InspireHand)
    assert isinstance(registry.create("gripper", "rh56"), InspireHand)  # alias
    assert isinstance(registry.create("gripper", "parallel-jaw"), ParallelJaw)


def test_disabling_one_gripper_keeps_the_other():
    registry = load_registry(disabled={"gripper_inspire"})
    assert "inspire" not in registry.names("gripper")
    assert "parallel-jaw" in registry.names("gripper")
