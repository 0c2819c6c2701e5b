"""PNG rendering of shapes and clouds."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.geometry import get_object

PNG = b"\x89PNG\r\n\x1a\n"


def test_import_does_not_load_matplotlib():
    # in a fresh interpreter: importing the geometry core and viz leaves matplotlib alone
    import subprocess

    code = "import sys, tactilekit.geometry, tactilekit.viz; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_render_shape_writes_png(tmp_path):
    from tactilekit.viz import render_shape

    shape = get_object("box-dr")
    pts, _ = shape.sample_surface(200, np.random.default_rng(0))
    out = render_shape(shape, tmp_path / "sub" / "box.png", points=pts, point_colors=pts[:, 2])
    data = out.read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000


def test_render_clouds_writes_png(tmp_path):
    from tactilekit.viz import render_clouds

    shape = get_object("ball-dr")
    rng = np.random.default_rng(1)
    gt, _ = shape.sample_surface(500, rng)
    clouds = {"belief": (gt + rng.normal(0, 1e-3, gt.shape), "tab:red"), "truth": (gt, None)}
    out = render_clouds(clouds, tmp_path / "c.png", mesh=shape, title="belief vs truth")
    assert out.read_bytes().startswith(PNG)
    with pytest.raises(InputError, match="colours"):
        render_clouds({"x": (gt, np.zeros(3))}, tmp_path / "bad.png")
