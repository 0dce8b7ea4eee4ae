"""Handle kinematics of the UR5 with Pinocchio: pose, frame Jacobian, inverse (Eq. 14), IK.

The Jacobian is Pinocchio's frame Jacobian of the grip frame in ``LOCAL_WORLD_ALIGNED``
convention: rows 0-2 map joint speeds [rad/s] to the grip point's linear velocity in the
base frame [m/s], rows 3-5 to the handle's angular velocity in the base frame [rad/s]
(the same convention as MuJoCo's ``mj_jacSite``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg
from scipy.linalg import lapack

from myoreach_sim.ur5_model import PinocchioRobot, load_pinocchio

DEFAULT_COND_THRESHOLD = 200.0
"""Condition number of J above which the inverse switches from LU to damped least squares."""
DEFAULT_DLS_DAMPING = 0.02
"""Damping factor of the damped least-squares inverse (units of J's singular values)."""


class IKError(RuntimeError):
    """Inverse kinematics did not converge to the requested pose."""


@dataclass(frozen=True)
class JointSpeedSolution:
    """Joint speeds solving ``J q_dot = xi`` and how they were obtained."""

    q_dot: np.ndarray
    """Joint speeds, shape (6,) [rad/s]."""
    condition: float
    """Condition number of J (LAPACK's 1-norm estimate)."""
    damped: bool
    """True when damped least squares was used instead of LU."""


def solve_joint_speeds(
    jacobian: np.ndarray,
    twist: np.ndarray,
    cond_threshold: float = DEFAULT_COND_THRESHOLD,
    damping: float = DEFAULT_DLS_DAMPING,
) -> JointSpeedSolution:
    """Joint speeds for a desired handle twist: ``q_dot = J^-1 xi`` (Eq. 14).

    Args:
        jacobian: frame Jacobian, shape (6, 6).
        twist: desired twist ``[v (m/s), omega (rad/s)]``, shape (6,).
        cond_threshold: above this condition number of J (1-norm, LAPACK ``gecon``
            estimate), use damped least squares
            ``J^T (J J^T + damping^2 I)^-1 xi`` instead of the LU solve.
        damping: DLS damping factor.

    Raises:
        ValueError: wrong shapes or non-finite input.
    """
    if jacobian.shape != (6, 6) or twist.shape != (6,):
        raise ValueError(f"expected J (6, 6) and xi (6,), got {jacobian.shape}, {twist.shape}")
    # LAPACK directly (lange / getrf / gecon / getrs): this runs at 500 Hz, and wrappers cost
    # more than the factorisation of a 6x6 matrix.
    anorm = lapack.dlange("1", jacobian)
    if not math.isfinite(anorm):
        raise ValueError("non-finite Jacobian")
    lu, piv, info = lapack.dgetrf(jacobian)
    if info == 0:
        rcond, _ = lapack.dgecon(lu, anorm, norm="1")
        cond = 1.0 / rcond if rcond > 0.0 else float("inf")
    else:
        cond = float("inf")
    if cond <= cond_threshold:
        q_dot, _ = lapack.dgetrs(lu, piv, twist)
        damped = False
    else:
        jjt = jacobian @ jacobian.T + damping**2 * np.eye(6)
        q_dot = jacobian.T @ scipy.linalg.solve(jjt, twist, assume_a="pos", check_finite=False)
        damped = True
    # One check on the result covers a non-finite twist (NaN/inf propagate).
    if not math.isfinite(float(q_dot.sum())):
        raise ValueError("non-finite twist")
    return JointSpeedSolution(q_dot, cond, damped)


class HandleKinematics:
    """Forward kinematics and Jacobian of the grip frame (Pinocchio)."""

    def __init__(self, robot: PinocchioRobot | None = None) -> None:
        self.robot = robot or load_pinocchio()
        self.model = self.robot.model
        self.data = self.model.createData()
        self.frame_id = self.robot.handle_frame_id

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grip position (3,) [m] and orientation (3, 3) in the base frame at joints ``q`` [rad]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), placement.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Frame Jacobian (6, 6), ``LOCAL_WORLD_ALIGNED``, at joints ``q`` [rad]."""
        return pin.computeFrameJacobian(
            self.model,
            self.data,
            np.asarray(q, dtype=float),
            self.frame_id,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )

    def pose_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (3,) [m], rotation (3, 3) and Jacobian (6, 6) in one pass."""
        q = np.asarray(q, dtype=float)
        jac = pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), placement.rotation.copy(), jac

    def inverse(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        q0: np.ndarray,
        tol: float = 1e-9,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Joint angles (6,) [rad] placing the grip at ``position`` (3,) [m] with ``rotation``.

        Damped Newton iterations on the SE(3) log error, starting from ``q0`` (6,) [rad].

        Raises:
            IKError: no convergence within ``max_iter`` iterations.
        """
        target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
        q = np.asarray(q0, dtype=float).copy()
        for _ in range(max_iter):
            p, r, jac = self.pose_and_jacobian(q)
            err = np.concatenate([target.translation - p, pin.log3(target.rotation @ r.T)])
            if np.linalg.norm(err) < tol:
                return q
            q = q + solve_joint_speeds(jac, err, cond_threshold=1e3, damping=1e-3).q_dot
        raise IKError(f"IK did not converge to {position} (residual {np.linalg.norm(err):.3g})")


def orientation_error(rotation: np.ndarray, rotation_desired: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] in the base frame taking ``rotation`` to ``rotation_desired``."""
    return np.asarray(pin.log3(rotation_desired @ rotation.T))
