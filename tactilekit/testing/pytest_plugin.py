"""pytest fixtures for plugin authors (loaded through the ``pytest11`` entry point).

Fixtures
--------
tactilekit_registry
    A freshly loaded plugin registry (entry points as installed), for asserting that
    your package's plugins are discovered: ``tactilekit_registry.get("gripper", "mine")``.
tactile_cloud
    A small tactile cloud on a sphere cap (:func:`tactilekit.testing.sphere_patch_cloud`).
rng
    A seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

import numpy as np
import pytest

from ..plugins import Registry, load_registry
from ..types import TactileCloud
from .conformance import sphere_patch_cloud


@pytest.fixture
def tactilekit_registry() -> Registry:
    return load_registry()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def tactile_cloud(rng: np.random.Generator) -> TactileCloud:
    return sphere_patch_cloud(rng)
