"""Test doubles for the simulator tests: analytic shapes and a small two-finger gripper.

They stand in for tactilekit.geometry shapes and the gripper plugins, with the same
methods the simulator uses, so these tests do not depend on those packages.
"""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.interfaces import FingerGroup, Gripper, TaxelLayout
from tactilekit.testing import palm_facing


class _Posed:
    def __init__(self, pose=None):
        self.pose = np.eye(4) if pose is None else np.asarray(pose, float)

    def _local(self, points):
        P = np.asarray(points, float).reshape(-1, 3)
        return (P - self.pose[:3, 3]) @ self.pose[:3, :3]

    def _to_world_dirs(self, v):
        return v @ self.pose[:3, :3].T

    @property
    def bounds(self):
        V = self._corners() @ self.pose[:3, :3].T + self.pose[:3, 3]
        return np.stack([V.min(0), V.max(0)])


class Sphere(_Posed):
    def __init__(self, radius, pose=None):
        super().__init__(pose)
        self.radius = float(radius)

    def with_pose(self, T):
        return Sphere(self.radius, T)

    def sdf(self, points):
        return np.linalg.norm(self._local(points), axis=1) - self.radius

    def normals_at(self, points):
        q = self._local(points)
        n = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        return self._to_world_dirs(n)

    def _corners(self):
        r = self.radius
        return np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)])

    def to_mesh(self):
        import trimesh

        m = trimesh.creation.icosphere(subdivisions=3, radius=self.radius)
        m.apply_transform(self.pose)
        return m


class Box(_Posed):
    def __init__(self, half_extents, pose=None):
        super().__init__(pose)
        self.half_extents = np.asarray(half_extents, float)

    def with_pose(self, T):
        return Box(self.half_extents, T)

    def sdf(self, points):
        d = np.abs(self._local(points)) - self.half_extents
        outside = np.linalg.norm(np.maximum(d, 0), axis=1)
        inside = np.minimum(d.max(axis=1), 0)
        return outside + inside

    def normals_at(self, points):
        q = self._local(points)
        d = np.abs(q) - self.half_extents
        out = np.maximum(d, 0) * np.sign(q)
        norm = np.linalg.norm(out, axis=1)
        n = np.zeros_like(q)
        o = norm > 0
        n[o] = out[o] / norm[o, None]
        k = np.argmax(d[~o], axis=1)
        n[np.flatnonzero(~o), k] = np.sign(q[~o][np.arange(len(k)), k])
        return self._to_world_dirs(n)

    def _corners(self):
        h = self.half_extents
        return np.array(
            [[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])]
        )

    def to_mesh(self):
        import trimesh

        m = trimesh.creation.box(extents=2 * self.half_extents)
        m.apply_transform(self.pose)
        return m


class Blob(Sphere):
    """A sphere the world does not recognise as a primitive: it takes the mesh path."""

    def with_pose(self, T):
        return Blob(self.radius, T)


def _grid(a, b, na, nb):
    A, B = np.meshgrid(np.linspace(*a, na), np.linspace(*b, nb), indexing="ij")
    return A.ravel(), B.ravel()


class Pincer(Gripper):
    """A box palm (normal +x of the root, 8x14 taxels) and two one-joint fingers.

    Fingers point along the root's +z, just behind the palm plane (so the palm touches a
    wall first), and swing toward each other in y; each has a 3x6 taxel grid on its
    inner face, up to the fingertip edge. The root has an off-centre inertial frame on purpose
    (pybullet places bodies by their centre of mass).
    """

    name = "pincer-test"
    capabilities = frozenset({"fingers", "palm"})

    def urdf(self) -> str:
        inertia = '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/>'

        def finger(name, y, axis):
            return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.02"/>{inertia}</inertial>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.02 0.01 0.06"/></geometry>
    </collision>
  </link>
  <joint name="{name}_joint" type="revolute">
    <parent link="base"/><child link="{name}"/>
    <origin xyz="-0.012 {y} 0.10"/><axis xyz="{axis} 0 0"/>
    <limit lower="0" upper="1.2" effort="1" velocity="1"/>
  </joint>"""

        return f"""<?xml version="1.0"?>
<robot name="pincer">
  <link name="base">
    <inertial><origin xyz="-0.005 0.01 0.05"/><mass value="0.3"/>{inertia}</inertial>
    <collision><origin xyz="-0.005 0 0.05"/><geometry><box size="0.01 0.08 0.10"/></geometry>
    </collision>
  </link>{finger("finger_a", 0.04, 1)}{finger("finger_b", -0.04, -1)}
</robot>
"""

    def mount(self) -> np.ndarray:
        T = np.eye(4)
        T[2, 3] = 0.01
        return T

    def palm_frame(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], float)
        T[:3, 3] = [0.0, 0.0, 0.05]
        return T

    def finger_groups(self) -> list[FingerGroup]:
        return [
            FingerGroup("a", ("finger_a_joint",), (0.0,), (1.2,)),
            FingerGroup("b", ("finger_b_joint",), (0.0,), (1.2,)),
        ]

    def taxels(self) -> TaxelLayout:
        y, z = _grid((-0.035, 0.035), (0.01, 0.09), 8, 14)
        palm = np.stack([np.zeros_like(y), y, z], 1)
        x, zf = _grid((-0.008, 0.008), (0.01, 0.06), 3, 6)
        fa = np.stack([x, np.full_like(x, -0.005), zf], 1)
        fb = np.stack([x, np.full_like(x, 0.005), zf], 1)
        pos = np.vstack([palm, fa, fb])
        nrm = np.vstack(
            [
                np.tile([1.0, 0, 0], (len(palm), 1)),
                np.tile([0, -1.0, 0], (18, 1)),
                np.tile([0, 1.0, 0], (18, 1)),
            ]
        )
        links = ["base"] * len(palm) + ["finger_a"] * 18 + ["finger_b"] * 18
        ids = np.r_[np.zeros(len(palm)), np.ones(18), np.full(18, 2)].astype(np.int32)
        return TaxelLayout(links, pos, nrm, ids, ["palm", "finger_a", "finger_b"])


@pytest.fixture(scope="session")
def pincer():
    return Pincer()


@pytest.fixture(scope="session")
def shapes():
    return {"Sphere": Sphere, "Box": Box, "Blob": Blob}


@pytest.fixture(scope="session")
def palm_pose_fn():
    return palm_facing
