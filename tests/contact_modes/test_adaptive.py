"""The adaptive mode: picks, per touch, an installed mode by the surfaces it declares."""

import numpy as np
import pytest
from tactilekit_plugins.contact_modes.adaptive import Adaptive, surface_class
from test_choreography import Hand, Jaw, RecordingRobot

from tactilekit import hookimpl, plugins
from tactilekit.errors import InputError
from tactilekit.interfaces import ContactMode
from tactilekit.types import Belief


def ball_and_plane():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(4000, 3))
    ball = 0.03 * u / np.linalg.norm(u, axis=1, keepdims=True)
    flat = np.c_[rng.uniform(-0.03, 0.03, (4000, 2)), np.zeros(4000)]
    return Belief(ball), Belief(flat)


class Sweeper(ContactMode):
    """A third-party mode for flat faces that needs nothing of the gripper."""

    name = "sweeper"
    surfaces = frozenset({"flat"})

    def interact(self, robot, rng):
        return {}


def test_rolls_on_curves_and_grazes_flats_with_the_installed_modes():
    ball, flat = ball_and_plane()
    mode = plugins.create("contact_mode", "adaptive")
    hand = Hand()
    assert mode.select(hand, ball, ball.points[0], None).name == "palm-rolling"
    assert mode.select(hand, flat, flat.points[0], None).name == "finger-grazing"
    # Before the first belief, and where the belief is too thin to tell: the flat mode.
    assert mode.select(hand, None, None, None).name == "finger-grazing"
    assert surface_class(ball, np.array([1.0, 0.0, 0.0])) is None


def test_a_plain_mode_selects_itself():
    mode = plugins.create("contact_mode", "rolling")
    ball, _ = ball_and_plane()
    assert mode.select(Hand(), ball, ball.points[0], None) is mode


def test_a_new_mode_joins_and_the_grippers_capabilities_decide():
    ball, flat = ball_and_plane()
    rolling = plugins.create("contact_mode", "rolling")
    grasp = plugins.create("contact_mode", "grasp")
    mode = Adaptive([rolling, grasp, Sweeper()])
    assert mode.select(Hand(), flat, flat.points[0], None).name == "sweeper"
    assert mode.select(Hand(), ball, ball.points[0], None).name == "palm-rolling"
    # The jaw has no palm to roll on: the only mode it can do serves curves too.
    assert mode.select(Jaw(), ball, ball.points[0], None).name == "sweeper"


def test_a_gripper_that_can_do_none_is_refused_before_anything_moves():
    mode = Adaptive([plugins.create("contact_mode", "rolling")])
    robot = RecordingRobot(Jaw())
    with pytest.raises(InputError, match="can do none of the modes it chooses among"):
        mode.run(robot, 0, np.random.default_rng(0))
    assert robot.calls == []


def test_chooses_among_modes_plugins_register(monkeypatch):
    plugin = type(
        "P",
        (),
        {
            "tactilekit_register_contact_modes": staticmethod(
                hookimpl(lambda register: register(Sweeper))
            )
        },
    )
    reg = plugins.load_registry([("sweeper_plugin", plugin)])
    monkeypatch.setattr(plugins, "_REGISTRY", reg)
    names = {m.name for m in Adaptive().modes}
    # grasp-release declares no surface, and no selector chooses another selector.
    assert names == {"finger-grazing", "palm-rolling", "sweeper"}


def test_run_touches_with_the_selected_mode():
    mode = Adaptive([plugins.create("contact_mode", "grazing")])
    inter = mode.run(RecordingRobot(Hand()), 3, np.random.default_rng(0))
    assert inter.mode == "finger-grazing" and inter.index == 3
