"""`tactilekit touch`: one interaction per mode, files written, bad input."""

import json

import pytest
from typer.testing import CliRunner

from tactilekit.cli import build_app
from tactilekit.record import read_recording


def run(*args):
    return CliRunner().invoke(build_app(), [str(a) for a in args])


@pytest.fixture(scope="module")
def volumes(tmp_path_factory):
    out = {}
    for mode in ("grasp", "grazing", "rolling"):
        d = tmp_path_factory.mktemp(mode)
        res = run("touch", "--mode", mode, "--object", "box-small", "--out", d, "--json")
        assert res.exit_code == 0, res.stderr
        out[mode] = (json.loads(res.stdout), d)
    return out


def test_each_mode_touches_and_writes_files(volumes):
    for mode, (data, d) in volumes.items():
        assert data["contact"] and data["contacts"] > 0, mode
        assert (d / "touch.png").stat().st_size > 10_000
        rec = read_recording(d / "touch.mcap")
        assert rec.complete and rec.topics["/cloud"].count == 1
        assert rec.topics["/joint_states"].count > 5


def test_sliding_and_rolling_gather_more_than_grasping(volumes):
    grasp = volumes["grasp"][0]["contact_volume_mm3"]
    assert volumes["grazing"][0]["contact_volume_mm3"] > 2 * grasp
    assert volumes["rolling"][0]["contact_volume_mm3"] > grasp


def test_no_contact_is_a_clear_failure(tmp_path):
    res = run("touch", "--direction", "0,0,-1", "--out", tmp_path)  # from under the post
    assert res.exit_code == 1
    assert "no contact within 150 mm" in res.stderr


def test_bad_input(tmp_path):
    res = run("touch", "--mode", "rolling", "--gripper", "parallel-jaw", "--out", tmp_path)
    assert res.exit_code == 2 and "needs a gripper with palm" in res.stderr
    res = run("touch", "--object", "bal-small", "--out", tmp_path)
    assert res.exit_code == 2 and "Did you mean 'ball-small'" in res.stderr
    res = run("touch", "--direction", "1,2", "--out", tmp_path)
    assert res.exit_code == 2 and "--direction" in res.stderr
    broken = tmp_path / "broken.stl"
    broken.write_text("solid x\nendsolid x\n")
    res = run("touch", "--object", broken, "--out", tmp_path)
    assert res.exit_code == 2 and "Traceback" not in res.stderr


def test_out_of_reach_start_is_a_clear_failure(tmp_path):
    # 50 cm beyond the object, away from the arm's base: past the UR5e's reach.
    res = run("touch", "--arm", "--standoff-mm", "500", "--direction", "1,0,0", "--out", tmp_path)
    assert res.exit_code == 1
    assert "out of the arm's reach" in res.stderr and "Traceback" not in res.stderr
