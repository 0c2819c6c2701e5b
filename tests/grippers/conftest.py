"""pybullet fixtures shared by the gripper tests: a loaded gripper and a probe sphere."""

from __future__ import annotations

import tempfile

import numpy as np
import pybullet as p
import pytest

from tactilekit.interfaces import Gripper
from tactilekit.sim import load_gripper

PROBE_RADIUS = 1e-4  # m: small against every tolerance below, large enough for GJK


class Loaded:
    """A gripper loaded in its own DIRECT pybullet client, with a tiny probe sphere."""

    def __init__(self, gripper: Gripper, client: int):
        self.gripper, self.c = gripper, client
        # the simulator's own loader, so these tests check the geometry it touches with
        with tempfile.TemporaryDirectory() as tmp:
            self.body = load_gripper(gripper, client, tmp)
        self.joint = {}
        self.link = {p.getBodyInfo(self.body, physicsClientId=client)[0].decode(): -1}
        self.info = {}
        for i in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, i, physicsClientId=client)
            self.joint[info[1].decode()] = i
            self.link[info[12].decode()] = i
            self.info[info[1].decode()] = info
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=PROBE_RADIUS, physicsClientId=client)
        self.probe = p.createMultiBody(0, shape, physicsClientId=client)

    def set_q(self, q: dict[str, float]) -> None:
        for name in self.joint:
            p.resetJointState(self.body, self.joint[name], q.get(name, 0.0), physicsClientId=self.c)

    def set_actuators(self, a: dict[str, float]) -> None:
        q = {}
        for g in self.gripper.finger_groups():
            q.update(zip(g.joints, g.joint_positions(a.get(g.name, 0.0)), strict=True))
        self.set_q(q)

    def link_pose(self, name: str) -> np.ndarray:
        """(4, 4) float64 pose of a link's URDF frame, as pybullet computes it."""
        i = self.link[name]
        if i == -1:  # a base's pose is its inertial frame: undo the inertial offset
            pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.c)
            ipos, iorn = p.getDynamicsInfo(self.body, -1, physicsClientId=self.c)[3:5]
            pos, orn = p.multiplyTransforms(pos, orn, *p.invertTransform(ipos, iorn))
        else:
            st = p.getLinkState(self.body, i, computeForwardKinematics=True, physicsClientId=self.c)
            pos, orn = st[4], st[5]
        T = np.eye(4)
        T[:3, :3] = np.reshape(p.getMatrixFromQuaternion(orn), (3, 3))
        T[:3, 3] = pos
        return T

    def world_taxels(self) -> tuple[np.ndarray, np.ndarray]:
        """Taxel positions (n, 3) and normals (n, 3) in the world at the current q."""
        tax = self.gripper.taxels()
        pos, nrm = np.zeros_like(tax.positions), np.zeros_like(tax.normals)
        for name in set(tax.links):
            k = tax.links == name
            T = self.link_pose(name)
            pos[k] = tax.positions[k] @ T[:3, :3].T + T[:3, 3]
            nrm[k] = tax.normals[k] @ T[:3, :3].T
        return pos, nrm

    def distance(self, point: np.ndarray, link: str | None = None) -> float:
        """Signed distance (m) from ``point`` to ``link`` (or the whole gripper); negative
        inside; ``inf`` when farther than 1 cm."""
        p.resetBasePositionAndOrientation(self.probe, point, (0, 0, 0, 1), physicsClientId=self.c)
        kw = {} if link is None else {"linkIndexA": self.link[link]}
        pts = p.getClosestPoints(self.body, self.probe, 0.01, physicsClientId=self.c, **kw)
        return min((c[8] for c in pts), default=np.inf) + PROBE_RADIUS


@pytest.fixture(scope="module")
def bullet():
    client = p.connect(p.DIRECT)
    yield client
    p.disconnect(client)


@pytest.fixture(scope="module")
def load(bullet):
    """``load(gripper)`` -> :class:`Loaded`, in a fresh world each time."""

    def _load(gripper: Gripper) -> Loaded:
        p.resetSimulation(physicsClientId=bullet)
        return Loaded(gripper, bullet)

    return _load
