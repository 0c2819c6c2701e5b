"""plugins/grippers/primitives: a primitive model becomes a URDF pybullet agrees with."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pybullet as p
import pytest
from tactilekit_plugins.grippers.primitives import (
    Box,
    Cylinder,
    build_urdf,
    joint,
    link,
    link_poses,
    urdf_text,
)

from tactilekit.transforms import axis_angle, make_pose


def _model():
    links = [
        link(
            "base",
            [Box((0.04, 0.04, 0.02), make_pose(t=(0, 0, 0.01)))],
            0.2,
            inertial_at_origin=True,
        ),
        link("arm", [Box((0.01, 0.01, 0.1), make_pose(t=(0, 0, 0.05)))], 0.05),
        link("tip", [Cylinder(0.005, 0.01, make_pose(axis_angle("x", np.pi / 2)))], 0.01),
    ]
    joints = [
        joint(
            "j1",
            "base",
            "arm",
            make_pose(axis_angle("z", 0.3), (0, 0, 0.02)),
            (0, 1, 0),
            "revolute",
            -1.0,
            1.0,
        ),
        joint("j2", "arm", "tip", make_pose(t=(0, 0, 0.1)), (1, 0, 0), "prismatic", 0.0, 0.02),
    ]
    return build_urdf("toy", links, joints)


def test_written_urdf_loads_with_the_same_kinematics_and_inertia():
    model = _model()
    q = {"j1": 0.7, "j2": 0.015}
    ours = link_poses(model, q)
    client = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "toy.urdf")
            with open(path, "w") as f:
                f.write(urdf_text(model))
            body = p.loadURDF(path, useFixedBase=True, physicsClientId=client)
        for i, (name, value) in enumerate(q.items()):
            info = p.getJointInfo(body, i, physicsClientId=client)
            assert info[1].decode() == name
            p.resetJointState(body, i, value, physicsClientId=client)
        assert p.getJointInfo(body, 0, physicsClientId=client)[8:10] == (-1.0, 1.0)
        for i, name in enumerate(("arm", "tip")):
            st = p.getLinkState(body, i, computeForwardKinematics=True, physicsClientId=client)
            R = np.reshape(p.getMatrixFromQuaternion(st[5]), (3, 3))
            np.testing.assert_allclose(st[4], ours[name][:3, 3], atol=1e-7)  # float32 inside
            np.testing.assert_allclose(R, ours[name][:3, :3], atol=1e-7)
        # a single box centred on its centre of mass keeps its analytic inertia
        mass, _, inertia = p.getDynamicsInfo(body, 0, physicsClientId=client)[:3]
        assert mass == pytest.approx(0.05)
        want = 0.05 / 12 * np.array([0.01**2 + 0.1**2, 0.01**2 + 0.1**2, 2 * 0.01**2])
        np.testing.assert_allclose(inertia, want, rtol=1e-9)
    finally:
        p.disconnect(client)


def test_bad_trees_are_refused_with_the_reason():
    base = link("base", [Box((0.1, 0.1, 0.1))], 1.0)
    with pytest.raises(ValueError, match="missing links"):
        build_urdf("bad", [base], [joint("j", "base", "nowhere", np.eye(4))])
    with pytest.raises(ValueError, match="invalid"):
        build_urdf(
            "bad", [base, link("b", [], 0.0)], [joint("j", "base", "b", np.eye(4), kind="hinge")]
        )
