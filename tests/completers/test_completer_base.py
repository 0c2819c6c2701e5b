"""Completer.complete: the checks, rng, timing and info keys every completer gets, and
the deprecation path for completers that override ``complete`` (plugin API 1.0)."""

import time
import types
import warnings

import numpy as np
import pytest

from tactilekit import hookimpl
from tactilekit.errors import InputError, PluginError
from tactilekit.interfaces import Completer
from tactilekit.plugins import load_registry
from tactilekit.testing import check_completer, sphere_patch_cloud
from tactilekit.types import Belief, TactileCloud

STANDARD_KEYS = {"completer", "time_s", "n_input", "n_distinct", "n_points", "n_samples"}


def ball(n_points, n_samples, rng, centre=(0.5, 0.0, 0.03), radius=0.03):
    """A noisy ball of ``n_samples`` samples: a stand-in prediction."""
    u = rng.normal(size=(n_samples, n_points, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    samples = np.asarray(centre) + radius * u
    return Belief(samples[0], u[0], samples if n_samples > 1 else None)


class Ball(Completer):
    """New style: implements _predict only; records what it was given."""

    name = "ball"

    def __init__(self, delay=0.0):
        self.delay = delay
        self.seen = None

    def _predict(self, cloud, n_points, n_samples, rng):
        self.seen = cloud
        time.sleep(self.delay)
        return ball(n_points, n_samples, rng)


def test_new_style_completer_passes_conformance_and_gets_the_standard_keys():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a new-style class defines without a warning

        class Quiet(Ball):
            name = "quiet"

    check_completer(Quiet())
    c = Ball(delay=0.05)
    cloud = sphere_patch_cloud(np.random.default_rng(0))
    dup = cloud.concat(cloud.select(np.arange(5)))  # five contacts read twice
    belief = c.complete(dup, 128, 2, np.random.default_rng(0))
    info = belief.info
    assert STANDARD_KEYS <= set(info)
    assert info["completer"] == "ball" and info["n_points"] == 128 and info["n_samples"] == 2
    assert info["n_input"] == len(dup) and info["n_distinct"] == len(cloud) == len(c.seen)
    assert 0.05 <= info["time_s"] < 5.0
    # _predict gets the checked cloud: unit normals, also where the input had none
    bare = TactileCloud.from_dict({"points": cloud.points})
    c.complete(bare, 16)
    assert np.allclose(np.linalg.norm(c.seen.normals, axis=1), 1.0)


def test_rng_default_is_seeded_and_an_int_seeds():
    c, cloud = Ball(), sphere_patch_cloud(np.random.default_rng(0))
    a, b = c.complete(cloud, 64), c.complete(cloud, 64)
    assert np.array_equal(a.points, b.points)  # None: a fixed seed, reproducible
    assert np.array_equal(c.complete(cloud, 64, rng=3).points, c.complete(cloud, 64, rng=3).points)
    assert not np.allclose(c.complete(cloud, 64, rng=3).points, a.points)
    with pytest.raises(InputError, match="rng must be"):
        c.complete(cloud, 64, rng="seed")


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"n_points": 0}, "n_points must be in 1..100000"),
        ({"n_points": 2.5}, "n_points must be an integer"),
        ({"n_points": True}, "n_points must be an integer"),
        ({"n_samples": 0}, "n_samples must be in 1..64"),
        ({"n_samples": 65}, "n_samples must be in 1..64"),
    ],
)
def test_bad_counts_are_refused_before_predict(kwargs, words):
    c = Ball()
    with pytest.raises(InputError, match=words):
        c.complete(sphere_patch_cloud(), **kwargs)
    assert c.seen is None


class Broken(Completer):
    name = "broken"

    def __init__(self, fault):
        self.fault = fault

    def _predict(self, cloud, n_points, n_samples, rng):
        b = ball(n_points, n_samples, rng)
        if self.fault == "count":
            return Belief(b.points[:-1])
        if self.fault == "nan":
            b.points[3] = np.nan
        if self.fault == "samples":
            b.samples = None
        if self.fault == "type":
            return b.points
        return b


@pytest.mark.parametrize(
    "fault, words",
    [
        ("count", "returned 63 points, 64 were asked for"),
        ("nan", "returned NaN or infinite values in 1 of 64 points"),
        ("samples", r"returned samples of shape None, expected \(2, 64, 3\)"),
        ("type", "returned ndarray, not a Belief"),
    ],
)
def test_malformed_output_is_a_plugin_error_naming_the_completer(fault, words):
    with pytest.raises(PluginError, match=f"completer 'broken' {words}"):
        Broken(fault).complete(sphere_patch_cloud(), 64, 2)


def define_old_style():
    class OldBall(Completer):
        """Written against plugin API 1.0: overrides complete, no _predict."""

        name = "oldball"

        def complete(self, cloud, n_points=2048, n_samples=1, rng=None):
            if not len(cloud) or not np.isfinite(cloud.points).all():
                raise InputError("no usable contacts")
            rng = rng or np.random.default_rng()
            b = ball(n_points, n_samples, rng)
            b.info["mine"] = 1
            return b

    return OldBall


def test_old_style_completer_warns_registers_and_works_unchanged():
    with pytest.warns(DeprecationWarning, match="OldBall overrides Completer.complete") as rec:
        OldBall = define_old_style()
    assert rec[0].filename == __file__  # points at the class statement
    hook = hookimpl(lambda register: register("oldball", OldBall))
    reg = load_registry(
        [("old", types.SimpleNamespace(tactilekit_register_completers=hook))], entry_points=False
    )
    assert reg.broken == [] and "oldball" in reg.names("completer")
    c = reg.create("completer", "oldball")
    check_completer(c)  # its own complete runs: two points are not refused by the base
    two = TactileCloud.from_dict({"points": [[0, 0, 0], [0, 0, 0.01]]})
    belief = c.complete(two, 32, rng=np.random.default_rng(0))
    assert belief.points.shape == (32, 3) and belief.info["mine"] == 1
    assert belief.info["completer"] == "oldball" and belief.info["time_s"] > 0
    assert belief.info["n_input"] == 2


def test_overriding_complete_over_a_new_style_predict_is_not_old_style():
    with warnings.catch_warnings():
        warnings.simplefilter("error")

        class Logged(Ball):
            def complete(self, cloud, n_points=2048, n_samples=1, rng=None):
                return super().complete(cloud, n_points, n_samples, rng)

    assert Logged().complete(sphere_patch_cloud(), 16).info["completer"] == "ball"


def test_a_class_with_neither_method_is_refused_at_registration():
    class Nothing(Completer):
        name = "nothing"

    hook = hookimpl(lambda register: register("nothing", Nothing))
    reg = load_registry(
        [("p", types.SimpleNamespace(tactilekit_register_completers=hook))], entry_points=False
    )
    assert "does not implement _predict" in reg.broken[0].error
