import numpy as np
import pytest

from tactilekit.sim import SKIN_DEPTH, SimRobot, TaxelSensor, World, contact_frame
from tactilekit.sim.sensing import pressure_from_sdf


def test_contact_frame_reports_exactly_the_taxels_inside_the_skin(shapes):
    sphere = shapes["Sphere"](0.05).with_pose(np.eye(4))
    gaps = np.array([-0.002, -0.0005, 0.0, 0.0004, 0.00099, 0.00101, 0.002, 0.01])
    dirs = np.random.default_rng(0).normal(size=(len(gaps), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = dirs * (0.05 + gaps)[:, None]
    f = contact_frame(sphere, pts, sensor_ids=np.arange(len(gaps)), time=1.5)
    expected = np.flatnonzero(gaps < SKIN_DEPTH)
    assert f.taxel_ids.tolist() == expected.tolist()
    assert f.sensor_ids.tolist() == expected.tolist()
    np.testing.assert_allclose(f.points, pts[expected])
    np.testing.assert_allclose(f.normals, dirs[expected], atol=1e-12)  # out of the object
    assert f.time == 1.5
    # deeper is harder, within [0, 1]
    assert np.all(np.diff(f.pressure) <= 0) and f.pressure.min() > 0 and f.pressure.max() <= 1


def test_pressure_model():
    d = np.array([0.002, 0.001, 0.0, -0.001, -0.002, -0.01])
    pr = pressure_from_sdf(d, skin_depth=0.001, saturation_depth=0.002)
    np.testing.assert_allclose(pr, [0.0, 0.0, 1 / 3, 2 / 3, 1.0, 1.0])


def test_contact_frame_with_no_contact_is_empty(shapes):
    f = contact_frame(shapes["Sphere"](0.05), np.array([[1.0, 0, 0]]))
    assert len(f) == 0 and f.points.shape == (0, 3)


def test_taxel_sensor_positions_follow_the_links(pincer, shapes, palm_pose_fn):
    with World(shapes["Sphere"](0.05), pincer, arm=False) as w:
        s = TaxelSensor(w)
        layout = pincer.taxels()
        assert len(s) == len(layout) == 112 + 36
        T = np.eye(4)
        T[:3, 3] = [0.2, -0.1, 0.3]
        w.set_hand_base(T)
        w.set_hand_joints([0.5, 0.0])
        pos = s.positions()
        palm = layout.links == "base"
        np.testing.assert_allclose(pos[palm], layout.positions[palm] + T[:3, 3], atol=1e-9)
        # finger_a rotates about the root x axis through its joint at (-0.012, 0.04, 0.10)
        c, sn = np.cos(0.5), np.sin(0.5)
        Rx = np.array([[1, 0, 0], [0, c, -sn], [0, sn, c]])
        fa = layout.links == "finger_a"
        want = layout.positions[fa] @ Rx.T + [-0.012, 0.04, 0.10] + T[:3, 3]
        np.testing.assert_allclose(pos[fa], want, atol=1e-6)
        np.testing.assert_allclose(s.skin_normals()[fa], layout.normals[fa] @ Rx.T, atol=1e-6)
        np.testing.assert_allclose(s.sdf(), w.shape.sdf(pos))


def test_palm_on_a_sphere_reads_its_surface(pincer, shapes, palm_pose_fn):
    with World(shapes["Sphere"](0.05), pincer, arm=False) as w:
        r = SimRobot(w)
        # palm plane 0.3 mm inside the sphere, facing it: a small disc of contacts
        r.reset_palm_pose(palm_pose_fn([0.5 - 0.05 + 0.0003, 0, 0.05], [1, 0, 0], [0, 1, 0]))
        f = r.read_tactile()
        assert len(f) > 0
        assert set(f.sensor_ids.tolist()) == {0}
        d = w.shape.sdf(f.points)
        assert np.all(d < SKIN_DEPTH)
        np.testing.assert_allclose(np.linalg.norm(f.normals, axis=1), 1.0)
        assert np.all(f.normals[:, 0] < -0.9)  # out of the sphere, toward the palm
        assert r.take_readings().points.shape == (0, 3)  # reading is not recording


@pytest.mark.parametrize("skin", [0.0005, 0.002])
def test_skin_depth_is_configurable(pincer, shapes, palm_pose_fn, skin):
    with World(shapes["Sphere"](0.05), pincer, arm=False) as w:
        r = SimRobot(w, skin_depth=skin)
        r.reset_palm_pose(palm_pose_fn([0.5 - 0.05 - 0.001, 0, 0.05], [1, 0, 0], [0, 1, 0]))
        # nearest taxel is about 1.3 mm from the sphere: inside a 2 mm skin only
        assert (len(r.read_tactile()) > 0) == (skin > 0.0015)
