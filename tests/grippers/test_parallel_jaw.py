"""The ``parallel-jaw`` gripper: a non-hand that the core must handle just as well."""

from __future__ import annotations

import numpy as np
import pytest
from tactilekit_plugins.grippers.parallel_jaw import ParallelJaw

from tactilekit.errors import InputError
from tactilekit.interfaces import ContactMode
from tactilekit.plugins import load_registry
from tactilekit.testing import check_gripper


@pytest.fixture(scope="module")
def jaw() -> ParallelJaw:
    return ParallelJaw()


@pytest.fixture(scope="module")
def loaded(load, jaw):
    return load(jaw)


def test_conforms(jaw):
    check_gripper(jaw)


def test_two_prismatic_jaws_with_an_85_mm_stroke(jaw, loaded):
    assert set(loaded.link) == {"flange", "left_jaw", "right_jaw"}
    for name in ("left_jaw_joint", "right_jaw_joint"):
        info = loaded.info[name]
        assert info[2] == 1  # JOINT_PRISMATIC
        assert info[8:10] == pytest.approx((0.0, 0.0425))
    (group,) = jaw.finger_groups()
    assert group.joints == ("left_jaw_joint", "right_jaw_joint")
    assert group.joint_positions(1.0) == pytest.approx([0.0425, 0.0425])


def test_pads_face_each_other_and_meet_when_closed(jaw, loaded):
    tax = jaw.taxels()
    assert tax.sensor_names == ["left_pad", "right_pad"]
    assert np.bincount(tax.sensor_ids).tolist() == [128, 128]
    assert jaw.sensor_shapes == {"left_pad": (16, 8), "right_pad": (16, 8)}
    left, right = tax.sensor_ids == 0, tax.sensor_ids == 1
    gaps = {}
    for a in (0.0, 0.5, 1.0):
        loaded.set_actuators({"jaws": a})
        pos, nrm = loaded.world_taxels()
        # Each pad's normal points at the other pad.
        towards = pos[right].mean(axis=0) - pos[left].mean(axis=0)
        assert nrm[left] @ towards == pytest.approx(np.full(128, np.linalg.norm(towards)))
        gaps[a] = pos[left, 1].mean() - pos[right, 1].mean()
    assert gaps == pytest.approx({0.0: 0.085, 0.5: 0.0425, 1.0: 0.0}, abs=1e-9)


def test_taxels_lie_on_the_jaw_faces(jaw, loaded):
    loaded.set_actuators({"jaws": 0.3})
    pos, nrm = loaded.world_taxels()
    for x, n, link in zip(pos, nrm, jaw.taxels().links, strict=True):
        assert abs(loaded.distance(x, link)) < 5e-4
        assert loaded.distance(x + 0.002 * n, link) > 0.0015
        assert loaded.distance(x - 0.0015 * n, link) < 0.0


def test_palm_frame_sits_between_the_pads_facing_the_approach(jaw, loaded):
    loaded.set_actuators({})
    pos, _ = loaded.world_taxels()
    F = jaw.palm_frame()
    np.testing.assert_allclose(F[:3, 3], pos.mean(axis=0), atol=1e-9)
    assert F[:3, 2] == pytest.approx([0.0, 0.0, 1.0])  # along tool z, between the jaws
    assert np.cross(F[:3, 2], F[:3, 0]) == pytest.approx(F[:3, 1])


def test_modes_that_need_a_palm_or_curling_refuse_it(jaw):
    class Rolling(ContactMode):
        name = "rolling-like"
        requires = frozenset({"palm"})

        def interact(self, robot, rng):
            return None

    assert jaw.capabilities == {"fingers", "power-grasp"}
    assert not any(g.curls for g in jaw.finger_groups())  # no "curl", no curling group
    with pytest.raises(InputError, match="palm"):
        Rolling().check(jaw)
    # And whatever modes are installed refuse it when it lacks what they require (a
    # mode may refuse more: adaptive refuses a gripper that can do none of its modes).
    registry = load_registry()
    for name in registry.names("contact_mode"):
        mode = registry.create("contact_mode", name)
        if not mode.requires <= jaw.capabilities:
            with pytest.raises(InputError):
                mode.check(jaw)
    registry.create("contact_mode", "grasp-release").check(jaw)  # needs fingers only


def test_built_once(jaw):
    assert jaw.urdf() is jaw.urdf() and jaw.taxels() is jaw.taxels()
    assert not jaw.taxels().normals.flags.writeable
