"""An arm as a pybullet body: joint state, tool flange pose, Jacobian, collision links.

The arm is an :class:`tactilekit.arms.ArmSpec` (the UR5e by default), loaded from its URDF
with a fixed base at the world origin (its base link is the world frame). pybullet numbers
its links after the URDF joints (the root link is -1). For the UR5e: 0
``base_link_inertia``, 1 shoulder, 2 upper arm, 3 forearm, 4-6 wrists 1-3, 7 flange,
8 tool0; the revolute joints are 1-6. The module constants below are the UR5e's (kept for
the sphere model and older imports); an :class:`ArmBody` carries its own arm's.
"""

from __future__ import annotations

import numpy as np

from ..arms import ArmSpec, UR5e
from ..errors import InputError
from ..kinematics import arm_limits
from ..transforms import quat_to_rows
from ._pb import p, quiet_stdout

#: The UR5e's links with collision geometry, pybullet indices (flange and tool0 have none).
COLLISION_LINKS = tuple(range(7))
#: The UR5e's base sits on the table by design, so it is never checked against it.
TABLE_EXEMPT_LINKS = (0,)
#: The UR5e's wrist link the gripper is bolted to (the hand touching it is no collision).
MOUNT_LINK = 6


def self_collision_pairs() -> list[tuple[int, int]]:
    """The UR5e's non-adjacent link pairs that can collide (adjacent links always touch)."""
    return [(a, b) for a in COLLISION_LINKS for b in COLLISION_LINKS if b > a + 1]


def configurations(q: np.ndarray, dof: int = 6) -> np.ndarray:
    """``q`` as a (k, dof) float64 batch of arm configurations (one (dof,) is a batch of
    one); InputError for any other shape."""
    Q = np.asarray(q, np.float64)
    if Q.ndim == 1:
        Q = Q[None]
    if Q.ndim != 2 or Q.shape[1] != dof:
        raise InputError(f"configurations must have shape (k, {dof}), got {np.shape(q)}")
    return Q


class ArmBody:
    """An arm in one pybullet client.

    Parameters
    ----------
    client : int
        pybullet physics client id.
    spec : ArmSpec, optional
        The arm; the UR5e when omitted.

    Attributes
    ----------
    spec : ArmSpec
    dof : int
        Number of arm joints, j.
    joint_names : tuple of str
    joint_indices : list of int
        pybullet joint index of each arm joint.
    tool0 : int
        pybullet link index of the tool flange (``spec.tool_link``).
    collision_links : tuple of int
        Links checked for collisions (-1: the root link).
    table_exempt_links : tuple of int
    mount_link : int
    lower, upper : (j,) float64
        Joint limits, rad.
    """

    joint_names = UR5e.joint_names

    def __init__(self, client: int, spec: ArmSpec | None = None):
        self.client = client
        self.spec = UR5e() if spec is None else spec
        self.joint_names = tuple(self.spec.joint_names)
        self.dof = len(self.joint_names)
        try:
            with quiet_stdout():  # "No inertial data for link ..." for the frame-only links
                self.id = p.loadURDF(
                    self.spec.urdf_path(), useFixedBase=True, physicsClientId=client
                )
        except p.error as exc:
            raise InputError(f"pybullet cannot load arm {self.spec.name!r}'s URDF: {exc}") from None
        root = p.getBodyInfo(self.id, physicsClientId=client)[0].decode()
        names: dict[str, int] = {"link:" + root: -1}
        self._parent: dict[int, int] = {}
        movable = 0
        for j in range(p.getNumJoints(self.id, physicsClientId=client)):
            info = p.getJointInfo(self.id, j, physicsClientId=client)
            names[info[1].decode()] = j
            names["link:" + info[12].decode()] = j
            self._parent[j] = info[16]
            movable += info[2] != p.JOINT_FIXED

        def link(name: str) -> int:
            if "link:" + name not in names:
                raise InputError(f"arm {self.spec.name!r}: its URDF has no link {name!r}")
            return names["link:" + name]

        missing = [n for n in self.joint_names if n not in names]
        if missing:
            raise InputError(f"arm {self.spec.name!r}: its URDF has no joints {missing}")
        self.joint_indices = [names[n] for n in self.joint_names]
        self.tool0 = link(self.spec.tool_link)
        if self.spec.collision_links is None:
            self.collision_links = tuple(
                j
                for j in range(-1, p.getNumJoints(self.id, physicsClientId=client))
                if p.getCollisionShapeData(self.id, j, physicsClientId=client)
            )
        else:
            self.collision_links = tuple(link(n) for n in self.spec.collision_links)
        self.table_exempt_links = tuple(link(n) for n in self.spec.table_exempt_links)
        self.mount_link = link(self.spec.mount_link)
        self._exempt = {frozenset((link(a), link(b))) for a, b in self.spec.self_collision_exempt}
        self.lower, self.upper = arm_limits(self.spec)
        # pybullet's Jacobian takes every movable joint of the body; the arm's URDF must
        # have only the arm's (a hand on the flange is the gripper plugin's, not the arm's)
        if movable != self.dof:
            raise InputError(
                f"arm {self.spec.name!r}: its URDF has {movable} movable joints, its spec"
                f" {self.dof}; strip the others (a hand is the gripper's)"
            )
        # tool0 has no inertial block, so its centre of mass frame is its link frame and
        # calculateJacobian's local point (relative to the COM) is the tool0 origin
        self._zeros = [0.0] * self.dof
        self._pairs: list[tuple[int, int]] | None = None
        self.q = np.zeros(self.dof)
        self.set_q(self.q)

    def _carrier(self, link: int) -> int:
        """The nearest ancestor of ``link`` with collision geometry (-2: none)."""
        k = self._parent.get(link, -2)
        while k >= 0 and k not in self.collision_links:
            k = self._parent.get(k, -2)
        return k if (k >= 0 or k in self.collision_links) else -2

    def self_collision_pairs(self) -> list[tuple[int, int]]:
        """Link pairs (a < b, pybullet indices) checked against each other: every pair of
        collision links except parent and child (through links without geometry) and the
        spec's :attr:`~tactilekit.arms.ArmSpec.self_collision_exempt`. For the UR5e, the
        same pairs as :func:`self_collision_pairs`."""
        if self._pairs is not None:
            return list(self._pairs)
        links = sorted(self.collision_links)
        out = []
        for i, a in enumerate(links):
            for b in links[i + 1 :]:
                if self._carrier(b) == a or self._carrier(a) == b:
                    continue
                if frozenset((a, b)) in self._exempt:
                    continue
                out.append((a, b))
        self._pairs = out
        return list(out)

    def set_q(self, q: np.ndarray) -> None:
        """Set the joint positions ``q : (j,)`` rad (no limit check)."""
        self.q = np.asarray(q, np.float64).reshape(self.dof).copy()
        p.resetJointStatesMultiDof(
            self.id, self.joint_indices, [[float(v)] for v in self.q], physicsClientId=self.client
        )

    def tool0_pose(self) -> np.ndarray:
        """(4, 4) float64 pose of the tool flange in the world at the current joints."""
        s = p.getLinkState(
            self.id, self.tool0, computeForwardKinematics=1, physicsClientId=self.client
        )
        # quat_to_rows: scipy's floats without scipy's per-call cost (once per state a
        # planner checks)
        (x, y, z), rows = s[4], quat_to_rows(s[5])
        return np.array([[*rows[0], x], [*rows[1], y], [*rows[2], z], [0.0, 0.0, 0.0, 1.0]])

    def jacobian(self) -> np.ndarray:
        """(6, j) float64 geometric Jacobian of the tool flange at the current joints,
        rows (v; w)."""
        lin, ang = p.calculateJacobian(
            self.id,
            self.tool0,
            [0.0, 0.0, 0.0],
            self.q.tolist(),
            self._zeros,
            self._zeros,
            physicsClientId=self.client,
        )
        return np.vstack([np.asarray(lin), np.asarray(ang)])

    def jacobian_at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobian (1, 6, j) and tool pose (1, 4, 4) at joints ``q : (1, j)``, leaving the
        arm there: the one-row source of :func:`tactilekit.kinematics.damped_least_squares`
        (pybullet's is about 15x faster than pytorch-kinematics' for a single row)."""
        self.set_q(q[0])
        return self.jacobian()[None], self.tool0_pose()[None]

    def inside_limits(self, q: np.ndarray) -> np.ndarray:
        """Whether joints ``q : (..., j)`` are inside the limits (1e-9 rad slack), per row
        (NaN joints are outside)."""
        with np.errstate(invalid="ignore"):
            return np.all((q >= self.lower - 1e-9) & (q <= self.upper + 1e-9), axis=-1)

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether the joints ``q : (j,)`` are inside the limits (1e-9 rad slack)."""
        return bool(np.all(self.inside_limits(np.asarray(q))))
