"""The UR5e as a pybullet body: joint state, tool0 pose, Jacobian, collision links.

The arm is loaded from the airo-models URDF with a fixed base at the world origin (its
``base_link`` is the world frame). pybullet numbers its links after the URDF joints:
0 ``base_link_inertia``, 1 shoulder, 2 upper arm, 3 forearm, 4-6 wrists 1-3, 7 flange,
8 tool0; the revolute joints are 1-6.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kinematics import UR5E_JOINTS, UR5E_LOWER, UR5E_UPPER, ur5e_urdf_path
from ..transforms import pose_from_quat
from ._pb import p, quiet_stdout

#: Links with collision geometry, pybullet indices (flange and tool0 have none).
COLLISION_LINKS = tuple(range(7))
#: The base sits on the table by design, so it is never checked against it.
TABLE_EXEMPT_LINKS = (0,)
#: The wrist link the gripper is bolted to (the hand touching it is not a collision).
MOUNT_LINK = 6


def self_collision_pairs() -> list[tuple[int, int]]:
    """Non-adjacent link pairs that can collide (adjacent links always touch)."""
    return [(a, b) for a in COLLISION_LINKS for b in COLLISION_LINKS if b > a + 1]


def configurations(q: np.ndarray) -> np.ndarray:
    """``q`` as a (k, 6) float64 batch of arm configurations (one (6,) is a batch of one);
    InputError for any other shape."""
    Q = np.asarray(q, np.float64)
    if Q.ndim == 1:
        Q = Q[None]
    if Q.ndim != 2 or Q.shape[1] != 6:
        raise InputError(f"configurations must have shape (k, 6), got {np.shape(q)}")
    return Q


class ArmBody:
    """The UR5e in one pybullet client.

    Parameters
    ----------
    client : int
        pybullet physics client id.
    """

    joint_names = UR5E_JOINTS

    def __init__(self, client: int):
        self.client = client
        with quiet_stdout():  # "No inertial data for link ..." for the frame-only links
            self.id = p.loadURDF(ur5e_urdf_path(), useFixedBase=True, physicsClientId=client)
        names = {}
        for j in range(p.getNumJoints(self.id, physicsClientId=client)):
            info = p.getJointInfo(self.id, j, physicsClientId=client)
            names[info[1].decode()] = j
            names["link:" + info[12].decode()] = j
        self.joint_indices = [names[n] for n in UR5E_JOINTS]
        self.tool0 = names["link:tool0"]
        self.lower = UR5E_LOWER.copy()
        self.upper = UR5E_UPPER.copy()
        # tool0 has no inertial block, so its centre of mass frame is its link frame and
        # calculateJacobian's local point (relative to the COM) is the tool0 origin
        self._zeros = [0.0] * 6
        self.q = np.zeros(6)
        self.set_q(self.q)

    def set_q(self, q: np.ndarray) -> None:
        """Set the six joint positions ``q : (6,)`` rad (no limit check)."""
        self.q = np.asarray(q, np.float64).reshape(6).copy()
        p.resetJointStatesMultiDof(
            self.id, self.joint_indices, [[float(v)] for v in self.q], physicsClientId=self.client
        )

    def tool0_pose(self) -> np.ndarray:
        """(4, 4) float64 pose of tool0 in the world at the current joints."""
        s = p.getLinkState(
            self.id, self.tool0, computeForwardKinematics=1, physicsClientId=self.client
        )
        return pose_from_quat(np.array(s[4]), np.array(s[5]))

    def jacobian(self) -> np.ndarray:
        """(6, 6) float64 geometric Jacobian of tool0 at the current joints, rows (v; w)."""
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
        """Jacobian (1, 6, 6) and tool0 pose (1, 4, 4) at joints ``q : (1, 6)``, leaving the
        arm there: the one-row source of :func:`tactilekit.kinematics.damped_least_squares`
        (pybullet's is about 15x faster than pytorch-kinematics' for a single row)."""
        self.set_q(q[0])
        return self.jacobian()[None], self.tool0_pose()[None]

    def inside_limits(self, q: np.ndarray) -> np.ndarray:
        """Whether joints ``q : (..., 6)`` are inside the limits (1e-9 rad slack), per row
        (NaN joints are outside)."""
        with np.errstate(invalid="ignore"):
            return np.all((q >= self.lower - 1e-9) & (q <= self.upper + 1e-9), axis=-1)

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether the joints ``q : (6,)`` are inside the limits (1e-9 rad slack)."""
        return bool(np.all(self.inside_limits(np.asarray(q))))
