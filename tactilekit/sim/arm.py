"""The UR5e as a pybullet body: joint state, tool0 pose, Jacobian, damped least squares.

The arm is loaded from the airo-models URDF with a fixed base at the world origin (its
``base_link`` is the world frame). pybullet numbers its links after the URDF joints:
0 ``base_link_inertia``, 1 shoulder, 2 upper arm, 3 forearm, 4-6 wrists 1-3, 7 flange,
8 tool0; the revolute joints are 1-6.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import UR5E_JOINTS, UR5E_LOWER, UR5E_UPPER, rotation_log, ur5e_urdf_path
from ._math import pose_matrix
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
        return pose_matrix(np.array(s[4]), np.array(s[5]))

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

    def within_limits(self, q: np.ndarray) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - 1e-9) and np.all(q <= self.upper + 1e-9))

    def solve_dls(
        self,
        target: np.ndarray,
        max_iterations: int = 30,
        damping: float = 1e-3,
        pos_tol: float = 1e-5,
        rot_tol: float = 1e-4,
        max_joint_step: float = 0.25,
    ) -> tuple[np.ndarray, bool]:
        """Damped least squares from the current joints to a tool0 target.

        Seeded from the current configuration, so small Cartesian steps take one or two
        iterations and the joints move continuously. Leaves the arm at the start
        configuration (the caller decides whether to commit the answer).

        Parameters
        ----------
        target : (4, 4) float64
            tool0 pose in the world.

        Returns
        -------
        q : (6,) float64
            The joints reached, rad.
        ok : bool
            Converged within ``pos_tol`` (m) and ``rot_tol`` (rad) inside the limits.
        """
        q0 = self.q.copy()
        q = q0.copy()
        ok = False
        for _ in range(max_iterations):
            T = self.tool0_pose()
            e = np.concatenate(
                [target[:3, 3] - T[:3, 3], rotation_log((target[:3, :3] @ T[:3, :3].T)[None])[0]]
            )
            if np.linalg.norm(e[:3]) < pos_tol and np.linalg.norm(e[3:]) < rot_tol:
                ok = True
                break
            J = self.jacobian()
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
            big = np.abs(dq).max()
            if big > max_joint_step:  # keep each iteration in the linear regime
                dq *= max_joint_step / big
            q = np.clip(q + dq, self.lower, self.upper)
            self.set_q(q)
        self.set_q(q0)
        return q, ok and self.within_limits(q)
