"""Arm forward and inverse kinematics with pytorch-kinematics, batched.

The arm is an :class:`tactilekit.arms.ArmSpec` (the UR5e of ``airo-models`` by default);
its URDF is passed to pytorch-kinematics as bytes (:meth:`ArmSpec.urdf_bytes`: the UR
URDFs' undeclared ``drake:`` attributes stripped, and the file starts with an
``<?xml encoding?>`` line). Joint vectors are (j,) for an arm of j joints.

Frames: the world is the arm's ``base_link`` frame, z up (the robot stands at the world
origin). ``tool0`` has z out of the flange. The *palm* frame is
``tool0 @ gripper.mount() @ gripper.palm_frame()`` (see :mod:`tactilekit.interfaces`).
Every pose that crosses this module's boundary is a (4, 4) float64 matrix; the
quaternions pytorch-kinematics uses inside are (w, x, y, z) and never leave it.

Precision: inverse kinematics runs in float32 (about 1.7x faster than float64 on 2 cores
for the same convergence rate), then every answer is polished with a few damped
least-squares steps and checked in float64 forward kinematics, so ``ok`` means the
float64 pose error is within ``pos_tol`` / ``rot_tol``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np
import pytorch_kinematics as pk
import torch

from .arms import ArmSpec, UR5e
from .errors import InputError
from .transforms import rotation_log

#: The UR5e's revolute joints, in chain order (:class:`tactilekit.arms.UR5e`).
UR5E_JOINTS: tuple[str, ...] = UR5e.joint_names
#: Joint limits, rad: +-2 pi except the elbow, +-pi (the URDF's values; the elbow limit
#: keeps the forearm from folding through the upper arm).
UR5E_LOWER = np.array(UR5e.lower)
UR5E_UPPER = -UR5E_LOWER
#: A comfortable configuration with tool0 in front of the robot, pointing down, rad.
UR5E_HOME = np.array(UR5e.home)
#: The damping (lambda^2 added to J J^T) of the float32 IK's second try after its
#: default 1e-9 met a singular matrix: about float32's resolution of the matrix's
#: entries (order 1), so the solve holds at any configuration.
SINGULAR_RETRY_DAMPING = 1e-6


def ur5e_urdf_path() -> str:
    """Path of the airo-models UR5e URDF (meshes beside it); pybullet loads it as is."""
    return UR5e().urdf_path()


@functools.lru_cache(maxsize=1)
def ur5e_urdf_bytes() -> bytes:
    """The UR5e URDF with the ``drake:`` attributes removed, as bytes for pk's parser."""
    return UR5e().urdf_bytes()


def _spec_key(arm: ArmSpec) -> tuple:
    return (type(arm), arm.name, arm.base_link, arm.tool_link, arm.urdf_path())


_CHAINS: dict[tuple, pk.SerialChain] = {}


def _chain(dtype: torch.dtype, arm: ArmSpec | None = None) -> pk.SerialChain:
    """The arm's serial chain from its base link to its tool link, cached per arm."""
    arm = UR5e() if arm is None else arm
    key = (*_spec_key(arm), dtype)
    if key not in _CHAINS:
        kw = {} if arm.base_link is None else {"root_link_name": arm.base_link}
        try:
            chain = pk.build_serial_chain_from_urdf(
                arm.urdf_bytes(), end_link_name=arm.tool_link, **kw
            )
        except Exception as exc:
            raise InputError(
                f"arm {arm.name!r}: pytorch-kinematics cannot build the chain to"
                f" {arm.tool_link!r}: {exc}"
            ) from None
        names = tuple(chain.get_joint_parameter_names())
        if names != tuple(arm.joint_names):
            raise InputError(
                f"arm {arm.name!r}: the chain's joints {list(names)} are not its"
                f" joint_names {list(arm.joint_names)}"
            )
        _CHAINS[key] = chain.to(dtype=dtype)
    return _CHAINS[key]


def arm_limits(arm: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits (lower, upper), each (dof,) float64 rad: the spec's, else the URDF's."""
    if arm.lower is not None and arm.upper is not None:
        lo, hi = np.asarray(arm.lower, np.float64), np.asarray(arm.upper, np.float64)
    else:
        lo, hi = (np.asarray(v, np.float64) for v in _chain(torch.float64, arm).get_joint_limits())
    if lo.shape != (arm.dof,) or hi.shape != (arm.dof,) or np.any(lo >= hi):
        raise InputError(f"arm {arm.name!r}: joint limits must be (dof,) with lower < upper")
    return lo.copy(), hi.copy()


def _as_q(q: np.ndarray, dof: int = 6) -> np.ndarray:
    a = np.asarray(q, np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != dof:
        raise InputError(f"arm configurations must have shape (k, {dof}), got {np.shape(q)}")
    return a


def _as_poses(T: np.ndarray) -> np.ndarray:
    a = np.asarray(T, np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise InputError(f"poses must have shape (k, 4, 4), got {np.shape(T)}")
    return a


def damped_least_squares(
    q: np.ndarray,
    targets: np.ndarray,
    jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int = 3,
    damping: float = 1e-3,
    max_step: float | None = None,
    pos_tol: float | None = None,
    rot_tol: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Damped least-squares steps from ``q`` toward tool0 ``targets``: the one local IK.

    Each iteration takes ``dq = J^T (J J^T + damping^2 I)^-1 e`` for the pose error
    ``e = (position error; rotation vector of R_target R^T)``, scaled down so no joint
    moves more than ``max_step``, and clipped to the limits. With tolerances, a row
    stops once its error is within them at the start of an iteration.

    Parameters
    ----------
    q : (k, j) float64
        Start joints, rad (j: the arm's DOF).
    targets : (k, 4, 4) float64
        tool0 poses in the world.
    jacobian : callable
        ``jacobian(q (k, j)) -> (J (k, 6, j), T (k, 4, 4))``: the geometric Jacobian of
        tool0 (rows v; w) and its pose. :meth:`ArmKinematics.jacobian` (pytorch-
        kinematics, batched) or the simulator's pybullet body (one row, faster).
    lower, upper : (j,) float64
        Joint limits, rad.
    max_step : float, optional
        Largest joint change per iteration (max-norm), rad; unlimited when omitted.
    pos_tol, rot_tol : float, optional
        Convergence tolerances, m and rad; without them every iteration runs.

    Returns
    -------
    q : (k, j) float64
    converged : (k,) bool
        Within both tolerances at the start of some iteration (all False without them).
    """
    q = _as_q(q, len(np.atleast_1d(lower))).copy()
    T = _as_poses(targets)
    converged = np.zeros(len(q), bool)
    check = pos_tol is not None and rot_tol is not None
    active = np.arange(len(q))  # the rows still iterating: converged ones leave the batch
    for _ in range(iterations):
        J, cur = jacobian(q[active])
        Ta = T[active]
        e = np.concatenate(
            [
                Ta[:, :3, 3] - cur[:, :3, 3],
                rotation_log(Ta[:, :3, :3] @ np.transpose(cur[:, :3, :3], (0, 2, 1))),
            ],
            axis=1,
        )
        if check:
            done = (np.linalg.norm(e[:, :3], axis=1) < pos_tol) & (
                np.linalg.norm(e[:, 3:], axis=1) < rot_tol
            )
            converged[active[done]] = True
            active, J, e = active[~done], J[~done], e[~done]
            if not len(active):
                break
        JJt = J @ np.transpose(J, (0, 2, 1)) + damping**2 * np.eye(6)
        dq = np.einsum("kji,kj->ki", J, np.linalg.solve(JJt, e[..., None])[..., 0])
        if max_step is not None:
            big = np.abs(dq).max(axis=1, keepdims=True)
            dq *= np.minimum(1.0, max_step / np.maximum(big, 1e-12))
        q[active] = np.clip(q[active] + dq, lower, upper)
    return q, converged


def pose_error(current: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and orientation error between poses.

    Parameters
    ----------
    current, target : (k, 4, 4) float64

    Returns
    -------
    pos_err : (k,) float64
        Distance between the origins, m.
    rot_err : (k,) float64
        Angle of ``target R^T current R``, rad.
    """
    c, t = _as_poses(current), _as_poses(target)
    pos = np.linalg.norm(t[:, :3, 3] - c[:, :3, 3], axis=1)
    rel = np.einsum("kji,kjl->kil", t[:, :3, :3], c[:, :3, :3])
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return pos, np.arccos(cos)


class ArmKinematics:
    """Batched kinematics of an arm's tool flange ("tool0") and of a gripper's palm.

    Parameters
    ----------
    tool_to_palm : (4, 4) float64, optional
        The palm frame in the tool flange, ``arm.flange @ gripper.mount() @
        gripper.palm_frame()``; identity (palm = flange) when omitted.
    arm : ArmSpec, optional
        The arm (:mod:`tactilekit.arms`); the UR5e when omitted.

    Attributes
    ----------
    arm : ArmSpec
    joint_names : tuple of str
    dof : int
        Number of arm joints, j.
    lower, upper : (j,) float64
        Joint limits, rad.
    """

    joint_names: tuple[str, ...] = UR5E_JOINTS

    def __init__(self, tool_to_palm: np.ndarray | None = None, arm: ArmSpec | None = None):
        self.tool_to_palm = np.eye(4) if tool_to_palm is None else np.asarray(tool_to_palm, float)
        if self.tool_to_palm.shape != (4, 4):
            raise InputError(f"tool_to_palm must be (4, 4), got {self.tool_to_palm.shape}")
        self.palm_to_tool = np.linalg.inv(self.tool_to_palm)
        self.arm = UR5e() if arm is None else arm
        self.joint_names = tuple(self.arm.joint_names)
        self.dof = len(self.joint_names)
        self.lower, self.upper = arm_limits(self.arm)
        # random IK starts: uniform over the limits within [-pi, pi] (every solution of a
        # +-2 pi joint has a 2 pi-equivalent there); for the UR5e exactly [-pi, pi]
        self._start_lo = np.maximum(self.lower, -np.pi)
        self._start_hi = np.minimum(self.upper, np.pi)
        self._c64 = _chain(torch.float64, self.arm)
        self._c32 = _chain(torch.float32, self.arm)

    @classmethod
    def for_gripper(cls, gripper, arm: ArmSpec | None = None) -> ArmKinematics:
        """Kinematics whose palm is ``gripper``'s palm (``flange @ mount() @ palm_frame()``)
        on ``arm`` (the UR5e when omitted)."""
        flange = np.eye(4) if arm is None else arm.flange_pose()
        palm = flange @ np.asarray(gripper.mount(), float) @ np.asarray(gripper.palm_frame(), float)
        return cls(palm, arm)

    def _q(self, q: np.ndarray) -> np.ndarray:
        return _as_q(q, self.dof)

    def _starts(self, rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
        if np.all(self._start_lo == -np.pi) and np.all(self._start_hi == np.pi):
            # the UR5e's draws exactly as before arms were plugins (scalar bounds)
            return rng.uniform(-np.pi, np.pi, size=(*shape, self.dof))
        return rng.uniform(self._start_lo, self._start_hi, size=(*shape, self.dof))

    # -- forward -------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> np.ndarray:
        """tool0 poses in the world.

        Parameters
        ----------
        q : (k, j) float64
            Joint positions, rad (a single (j,) configuration is accepted too).

        Returns
        -------
        T : (k, 4, 4) float64
        """
        qt = torch.as_tensor(self._q(q), dtype=torch.float64)
        with torch.no_grad():
            return self._c64.forward_kinematics(qt).get_matrix().numpy().copy()

    def palm_fk(self, q: np.ndarray) -> np.ndarray:
        """Palm poses in the world, (k, 4, 4) float64, for ``q : (k, j)``."""
        return self.fk(q) @ self.tool_to_palm

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Geometric Jacobian of tool0 in the world frame, and the tool0 poses.

        Returns
        -------
        J : (k, 6, j) float64
            Rows (vx, vy, vz, wx, wy, wz) per joint velocity.
        T : (k, 4, 4) float64
        """
        qt = torch.as_tensor(self._q(q), dtype=torch.float64)
        with torch.no_grad():
            J, T = self._c64.jacobian(qt, ret_eef_pose=True)
        return J.numpy().copy(), T.numpy().copy()

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(k,) bool: every joint of ``q : (k, j)`` inside its limits."""
        a = self._q(q)
        return np.all((a >= self.lower - tol) & (a <= self.upper + tol), axis=1)

    # -- inverse -------------------------------------------------------------------------
    def ik(
        self,
        targets: np.ndarray,
        seed: np.ndarray | None = None,
        frame: str = "palm",
        num_retries: int = 10,
        max_iterations: int = 50,
        pos_tol: float = 1e-3,
        rot_tol: float = 1e-2,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Joint solutions for a batch of target poses.

        Parameters
        ----------
        targets : (k, 4, 4) float64
            Target poses of ``frame`` in the world.
        seed : (j,) or (k, j) float64, optional
            Current joints: tried first, and among several converged solutions the one
            closest to the seed (joint max-norm, after shifting joints by 2 pi where the
            limits allow) is returned. Without a seed, the lowest-error solution.
        frame : {"palm", "tool0"}
        num_retries : int
            Starting configurations per target (the seed counts as one).
        max_iterations : int
        pos_tol, rot_tol : float
            Tolerances of the float64 check that decides ``ok``, m and rad.
        rng : numpy.random.Generator, optional
            Draws the random starts; a fixed-seed generator when omitted (reproducible).

        Returns
        -------
        solutions : (k, j) float64
            Joint positions within the limits, rad (best effort where not ok).
        ok : (k,) bool
            The solution reaches its target within the tolerances.
        """
        T = _as_poses(targets)
        if frame == "palm":
            T = T @ self.palm_to_tool
        elif frame != "tool0":
            raise InputError(f"ik frame must be 'palm' or 'tool0', got {frame!r}")
        k = len(T)
        if k == 0:
            return np.zeros((0, self.dof)), np.zeros(0, bool)
        out = np.zeros((k, self.dof))
        ok = np.zeros(k, bool)
        if seed is not None:
            # local answer first: damped least squares from the seed keeps the arm in the
            # same branch (continuous motion, small joint moves); only targets it cannot
            # reach go to the global multi-start solver
            s = np.broadcast_to(np.clip(self._q(seed), self.lower, self.upper), (k, self.dof))
            # rows stop once far inside the tolerances (DLS converges quadratically
            # there, so this costs a step or two more than the tolerance itself and keeps
            # the answer as exact as running all iterations): most targets take 5-15
            # iterations of the 50, and a row that converged leaves the batch
            q, _ = damped_least_squares(
                s,
                T,
                self.jacobian,
                self.lower,
                self.upper,
                max_iterations,
                max_step=0.3,
                pos_tol=pos_tol * 1e-3,
                rot_tol=rot_tol * 1e-3,
            )
            pos, rot = pose_error(self.fk(q), T)
            ok = (pos <= pos_tol) & (rot <= rot_tol) & self.within_limits(q)
            out[ok] = q[ok]
            if ok.all():
                return out, ok
        todo = np.flatnonzero(~ok)
        q, ok_g = self._ik_global(
            T[todo],
            None if seed is None else np.broadcast_to(self._q(seed), (k, self.dof))[todo],
            num_retries,
            max_iterations,
            pos_tol,
            rot_tol,
            rng,
        )
        out[todo] = q
        ok[todo] = ok_g
        return out, ok

    def ik_candidates(
        self,
        target: np.ndarray,
        num_retries: int = 64,
        frame: str = "palm",
        pos_tol: float = 1e-3,
        rot_tol: float = 1e-2,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Every distinct converged solution (m, j) for one target pose (4, 4).

        The caller picks among the arm's branches, e.g. the first collision-free one.
        """
        T = _as_poses(np.asarray(target)[None])
        if frame == "palm":
            T = T @ self.palm_to_tool
        rng = np.random.default_rng(0) if rng is None else rng
        starts = self._starts(rng, (1, max(1, int(num_retries))))
        cand, _, _ = self._solve_starts(T, starts, 50, early_stop=False)
        q = self.polish(cand[0], np.repeat(T, len(cand[0]), axis=0), frame="tool0")
        pos, rot = pose_error(self.fk(q), np.repeat(T, len(q), axis=0))
        q = q[(pos <= pos_tol) & (rot <= rot_tol) & self.within_limits(q)]
        if not len(q):
            return q
        _, first = np.unique(np.round(q, 2), axis=0, return_index=True)
        return q[np.sort(first)]

    def _ik_global(self, T, seed, num_retries, max_iterations, pos_tol, rot_tol, rng):
        k = len(T)
        rng = np.random.default_rng(0) if rng is None else rng
        R = max(1, int(num_retries))
        # random starts in [-pi, pi]: every solution has a 2 pi-equivalent there
        starts = self._starts(rng, (k, R))
        if seed is not None:
            starts[:, 0] = np.clip(seed, self.lower, self.upper)
        cand, conv, err = self._solve_starts(T, starts, max_iterations)
        if seed is not None:
            cand = self._toward(cand, seed[:, None, :])
            dist = np.abs(cand - seed[:, None, :]).max(axis=2)
            score = np.where(conv, dist, 1e3 + err)
        else:
            score = np.where(conv, err, 1e3 + err)
        best = cand[np.arange(k), np.argmin(score, axis=1)]
        best = self.polish(best, T, frame="tool0")
        pos, rot = pose_error(self.fk(best), T)
        ok = (pos <= pos_tol) & (rot <= rot_tol) & self.within_limits(best)
        return best, ok

    def _solve_starts(self, T, starts, max_iterations, early_stop=True):
        """pytorch-kinematics' batched IK from ``starts`` (k, R, j): solutions, converged,
        errors, each per start."""
        lim = torch.as_tensor(np.stack([self.lower, self.upper], 1), dtype=torch.float32)
        target = pk.Transform3d(matrix=torch.as_tensor(T, dtype=torch.float32))

        def solve(regularization: float | None):
            extra = {} if regularization is None else {"regularlization": regularization}
            solver = pk.PseudoInverseIK(
                self._c32,
                retry_configs=torch.as_tensor(starts[0], dtype=torch.float32),
                joint_limits=lim,
                max_iterations=max_iterations,
                early_stopping_any_converged=early_stop,
                **extra,  # pytorch-kinematics spells it so
            )
            # per-target starts: pk reshapes any (k * R * j)-element tensor itself, but
            # only accepts (R, j) in its constructor
            solver.initial_config = torch.as_tensor(starts, dtype=torch.float32)
            with torch.no_grad():
                return solver.solve(target)

        try:
            sol = solve(None)
        except torch.linalg.LinAlgError:
            # An iterate that sits on a singularity with its error already near zero makes
            # J J^T + 1e-9 I (pk's default) singular in float32, and the whole batch
            # fails. Only then solve again with damping float32 can hold, so every batch
            # that solved keeps its answers bit for bit.
            sol = solve(SINGULAR_RETRY_DAMPING)
        cand = sol.solutions.numpy().astype(np.float64)  # (k, R, j)
        conv = sol.converged.numpy()
        err = (sol.err_pos + sol.err_rot).numpy()
        return cand, conv, err

    def polish(
        self,
        q: np.ndarray,
        targets: np.ndarray,
        frame: str = "palm",
        iterations: int = 3,
        damping: float = 1e-3,
        max_step: float | None = None,
    ) -> np.ndarray:
        """A few float64 damped least-squares steps toward ``targets``, kept within limits
        (:func:`damped_least_squares` with this arm's batched Jacobian).

        Parameters
        ----------
        q : (k, j) float64
        targets : (k, 4, 4) float64
        frame : {"palm", "tool0"}
        max_step : float, optional
            Largest joint change per iteration (max-norm), rad; unlimited when omitted.

        Returns
        -------
        q : (k, j) float64
        """
        T = _as_poses(targets)
        if frame == "palm":
            T = T @ self.palm_to_tool
        q, _ = damped_least_squares(
            q, T, self.jacobian, self.lower, self.upper, iterations, damping, max_step
        )
        return q

    def _toward(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Shift joints by multiples of 2 pi toward ``ref`` where the limits allow."""
        shifted = q + 2 * np.pi * np.round((ref - q) / (2 * np.pi))
        inside = (shifted >= self.lower) & (shifted <= self.upper)
        return np.where(inside, shifted, q)


@functools.lru_cache(maxsize=8)
def _cached(key: bytes) -> ArmKinematics:
    return ArmKinematics(np.frombuffer(key, np.float64).reshape(4, 4).copy())


_BY_ARM: dict[tuple, ArmKinematics] = {}


def arm_kinematics(arm: ArmSpec, tool_to_palm: np.ndarray | None = None) -> ArmKinematics:
    """A (cached) :class:`ArmKinematics` of ``arm`` for ``tool_to_palm`` (identity when
    omitted)."""
    T = np.eye(4) if tool_to_palm is None else np.asarray(tool_to_palm, np.float64)
    key = (*_spec_key(arm), np.ascontiguousarray(T).tobytes())
    if key not in _BY_ARM:
        _BY_ARM[key] = ArmKinematics(T, arm)
    return _BY_ARM[key]


def ur5e_kinematics(
    tool_to_palm: np.ndarray | Sequence[Sequence[float]] | None = None,
) -> ArmKinematics:
    """A (cached) :class:`ArmKinematics` for ``tool_to_palm`` (identity when omitted)."""
    T = np.eye(4) if tool_to_palm is None else np.asarray(tool_to_palm, np.float64)
    return _cached(np.ascontiguousarray(T).tobytes())
