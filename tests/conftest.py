import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import pytest

from tactilekit import plugins


@pytest.fixture(autouse=True)
def _fresh_registry(monkeypatch):
    """Each test sees the installed plugins, unaffected by another test's registry."""
    monkeypatch.delenv(plugins.DISABLE_ENV, raising=False)
    plugins.reset_registry()
    yield
    plugins.reset_registry()
