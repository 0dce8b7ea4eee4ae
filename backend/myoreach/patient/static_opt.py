"""Static optimisation: muscle activations that produce given joint torques.

For each instant, solve

    minimise  sum_i a_i^2 + sum_j r_j^2
    subject to  sum_i R_ji (F_i a_i + P_i) + R_max r_j = tau_j,   0 <= a_i <= 1,

over all muscle actuators i (``MUSCLE_NAMES``: the 11 channels' and the extra ones), with R
the moment arms (15, 4) [m], F the active force capacity at the current fibre length
and velocity [N], P the passive force [N], and r weak "reserve" torque generators (strength
``R_max`` [N m], as in OpenSim's static optimisation) that keep the problem feasible when the
muscles cannot produce a torque (they should stay small). The equality is enforced by a
large penalty weight and the bounded least squares is solved by ``scipy.optimize.lsq_linear``.
Channel activations are then ``ArmModel.channel_matrix @ a``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import lsq_linear

from myoreach.patient.arm_model import ArmModel, ArmModelError

FloatArray = npt.NDArray[np.float64]

#: Strength of each reserve torque generator [N m] (using it fully costs as much as a muscle
#: at full activation).
RESERVE_TORQUE = 1.0

#: Penalty weight on the torque equality [1/(N m)].
TORQUE_WEIGHT = 300.0


@dataclass(frozen=True)
class ActivationSolution:
    """Result of :func:`solve_activations`.

    Attributes:
        activation: Channel activations (11,) in [0, 1], CHANNEL_NAMES order (the actuator
            activations if :func:`solve_activations` was given no channel matrix).
        reserve: Reserve torques (4,) [N m] still needed (0 if the muscles suffice).
        torque_error: Norm of the remaining torque mismatch [N m].
        extra: Activations of the actuators after the channel ones (``EXTRA_MUSCLES`` order).
    """

    activation: FloatArray
    reserve: FloatArray
    torque_error: float
    extra: FloatArray = field(default_factory=lambda: np.zeros(0))


def solve_activations(
    moment_arms: FloatArray,
    active_force: FloatArray,
    passive_force: FloatArray,
    torque: FloatArray,
    channel_matrix: FloatArray | None = None,
) -> ActivationSolution:
    """Minimum-sum-of-squares activations for joint torques ``torque`` (4,) [N m].

    Args:
        moment_arms: (n_muscles, 4) [m], see :meth:`ArmModel.moment_arms`.
        active_force: (n_muscles,) [N] force at full activation
            (:meth:`ArmModel.muscle_forces`).
        passive_force: (n_muscles,) [N] passive force.
        torque: (4,) [N m] joint torques the muscles must produce.
        channel_matrix: (n_channels, n_muscles) map from actuator to channel activations
            (:attr:`ArmModel.channel_matrix`); actuators after the first ``n_channels`` go to
            ``ActivationSolution.extra``. ``None``: ``activation`` = actuator activations.
    """
    r = np.asarray(moment_arms, dtype=np.float64)
    n_m, n_j = r.shape
    tau = np.asarray(torque, dtype=np.float64)
    if tau.shape != (n_j,) or not np.all(np.isfinite(tau)):
        raise ArmModelError(f"torque must be a finite ({n_j},) array, got {torque!r}")
    a_mat = r.T * np.asarray(active_force)[None, :]  # (4, 11): torque per unit activation
    b = tau - r.T @ np.asarray(passive_force)
    w = TORQUE_WEIGHT
    big = np.zeros((n_j + n_m + n_j, n_m + n_j))
    big[:n_j, :n_m] = w * a_mat
    big[:n_j, n_m:] = w * RESERVE_TORQUE * np.eye(n_j)
    big[n_j:, :] = np.eye(n_m + n_j)
    rhs = np.concatenate([w * b, np.zeros(n_m + n_j)])
    lower = np.concatenate([np.zeros(n_m), np.full(n_j, -np.inf)])
    upper = np.concatenate([np.ones(n_m), np.full(n_j, np.inf)])
    sol = lsq_linear(big, rhs, bounds=(lower, upper), method="bvls")
    act = np.clip(sol.x[:n_m], 0.0, 1.0)
    res = sol.x[n_m:] * RESERVE_TORQUE
    err = float(np.linalg.norm(a_mat @ act + res - b))
    if channel_matrix is None:
        return ActivationSolution(activation=act, reserve=res, torque_error=err)
    mix = np.asarray(channel_matrix, dtype=np.float64)
    if mix.ndim != 2 or mix.shape[1] != n_m:
        raise ArmModelError(f"channel_matrix must be (n_channels, {n_m}), got {mix.shape}")
    return ActivationSolution(
        activation=np.clip(mix @ act, 0.0, 1.0),
        reserve=res,
        torque_error=err,
        extra=act[mix.shape[0] :],
    )


def activations_for_torque(
    arm: ArmModel, q: npt.ArrayLike, torque: npt.ArrayLike, qdot: npt.ArrayLike | None = None
) -> ActivationSolution:
    """Activations producing ``torque`` (4,) [N m] at posture ``q`` (4,) [rad]: recorded
    channels in ``activation`` (11,), the extra actuators in ``extra``."""
    moment = arm.moment_arms(q)
    active, passive = arm.muscle_forces(q, qdot)
    tau = np.asarray(torque, dtype=np.float64)
    return solve_activations(moment, active, passive, tau, channel_matrix=arm.channel_matrix)


def isometric_torque(
    arm: ArmModel,
    q: npt.ArrayLike,
    hand_force_xy: npt.ArrayLike,
    R_seat_model: npt.ArrayLike | None = None,
) -> FloatArray:
    """Joint torques (4,) [N m] for the hand to push on the handle with ``hand_force_xy`` [N].

    The handle pushes back with the opposite force, so the muscles must produce
    ``J^T F_hand`` (J: grip Jacobian in the model frame). The force is horizontal in the robot
    frame; ``R_seat_model`` (3, 3) (from :class:`~myoreach.patient.ik.HandPosture`, the
    thorax axes when the trunk leans or turns) brings it into the model frame (identity if
    ``None``). Gravity is carried by the support plate (the paper's forearm rests on it), so it
    does not appear.
    """
    f = np.asarray(hand_force_xy, dtype=np.float64)
    if f.shape != (2,) or not np.all(np.isfinite(f)):
        raise ArmModelError(f"hand force must be a finite (Fx, Fy) [N], got {hand_force_xy!r}")
    f3 = np.array([f[0], f[1], 0.0])
    if R_seat_model is not None:
        rot = np.asarray(R_seat_model, dtype=np.float64)
        if rot.shape != (3, 3):
            raise ArmModelError(f"R_seat_model must be (3, 3), got shape {rot.shape}")
        f3 = rot.T @ f3
    jac = arm.hand_jacobian(q)
    return np.asarray(jac.T @ f3, dtype=np.float64)
