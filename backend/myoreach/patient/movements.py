"""The paper's three validation movements (section 3.1) and their muscle activations.

Each movement holds a load (a dumbbell of ``load_kg`` [kg]) in the hand: rest, a smooth
(minimum-jerk) rise of one joint, hold-free return. Joint torques come from MuJoCo's inverse
dynamics (gravity, inertia), activations from static optimisation at every time step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.arm_model import JOINT_NAMES, ArmModel, ArmModelError
from myoreach.patient.static_opt import activations_for_torque

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MovementSpec:
    """A single-joint movement: rest ``t_rest`` [s], rise ``t_up`` [s], return ``t_down`` [s].

    Attributes:
        joint: Index into ``JOINT_NAMES`` of the moving joint.
        amplitude_deg: Range of the movement [deg].
        q_start_deg: Posture at rest (4,) [deg].
    """

    joint: int
    amplitude_deg: float
    t_rest: float
    t_up: float
    t_down: float
    q_start_deg: tuple[float, float, float, float]

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return self.t_rest + self.t_up + self.t_down


MOVEMENTS: Final[dict[str, MovementSpec]] = {
    # paper: upright 2 s, to 90 deg in 5 s, back in 2 s
    "shoulder-abduction": MovementSpec(0, 90.0, 2.0, 5.0, 2.0, (0.0, 0.0, 0.0, 0.0)),
    "shoulder-flexion": MovementSpec(1, 90.0, 2.0, 5.0, 2.0, (0.0, 0.0, 0.0, 0.0)),
    # paper: upright 3 s, forearm to 130 deg in 2 s, back in 2 s; shoulder elevated 10 deg
    "elbow-flexion": MovementSpec(3, 130.0, 3.0, 2.0, 2.0, (0.0, 10.0, 0.0, 0.0)),
}


@dataclass(frozen=True)
class MovementResult:
    """Time courses of a simulated movement.

    Attributes:
        t: Time (n,) [s].
        q: Joint angles (n, 4) [rad], ``JOINT_NAMES`` order.
        torque: Joint torques the muscles must supply (n, 4) [N m] (inverse dynamics, minus
            what a joint limit carries when the joint rests on it).
        activation: Muscle activations (n, 11), ``CHANNEL_NAMES`` order.
        reserve: Reserve torques (n, 4) [N m] the muscles could not supply.
    """

    t: FloatArray
    q: FloatArray
    torque: FloatArray
    activation: FloatArray
    reserve: FloatArray

    def mean_activation(self) -> dict[str, float]:
        """Mean activation of each muscle over the movement, by name."""
        return {
            n: float(v) for n, v in zip(CHANNEL_NAMES, self.activation.mean(axis=0), strict=True)
        }


def _min_jerk(s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Minimum-jerk profile on s in [0, 1]: position, d/ds, d2/ds2."""
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = 30 * s**2 - 60 * s**3 + 30 * s**4
    ddp = 60 * s - 180 * s**2 + 120 * s**3
    return p, dp, ddp


def movement_trajectory(
    spec: MovementSpec, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Time (n,) [s] and q, qdot, qacc (n, 4) [rad, rad/s, rad/s^2] of a movement."""
    t = np.arange(0.0, spec.duration + 1e-9, dt)
    amp = np.deg2rad(spec.amplitude_deg)
    x = np.zeros_like(t)
    xd = np.zeros_like(t)
    xdd = np.zeros_like(t)
    up = (t >= spec.t_rest) & (t < spec.t_rest + spec.t_up)
    s = (t[up] - spec.t_rest) / spec.t_up
    p, dp, ddp = _min_jerk(s)
    x[up], xd[up], xdd[up] = amp * p, amp * dp / spec.t_up, amp * ddp / spec.t_up**2
    down = t >= spec.t_rest + spec.t_up
    s = np.clip((t[down] - spec.t_rest - spec.t_up) / spec.t_down, 0.0, 1.0)
    p, dp, ddp = _min_jerk(s)
    x[down] = amp * (1 - p)
    xd[down] = -amp * dp / spec.t_down
    xdd[down] = -amp * ddp / spec.t_down**2
    q = np.tile(np.deg2rad(spec.q_start_deg), (t.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    q[:, spec.joint] += x
    qd[:, spec.joint] = xd
    qdd[:, spec.joint] = xdd
    return t, q, qd, qdd


def simulate_movement(
    arm: ArmModel, name: str, load_kg: float = 5.0, dt: float = 0.02
) -> MovementResult:
    """Activations over one of ``MOVEMENTS`` holding ``load_kg`` [kg], sampled every ``dt`` [s].

    Raises:
        ArmModelError: unknown movement, negative load or non-positive ``dt``.
    """
    if name not in MOVEMENTS:
        raise ArmModelError(f"unknown movement {name!r}; choose from {', '.join(MOVEMENTS)}")
    if not dt > 0:
        raise ArmModelError(f"dt must be > 0, got {dt}")
    t, q, qd, qdd = movement_trajectory(MOVEMENTS[name], dt)
    torque = np.zeros_like(q)
    act = np.zeros((t.size, arm.n_channels))
    res = np.zeros_like(q)
    lo, hi = arm.joint_range[:, 0], arm.joint_range[:, 1]
    for k in range(t.size):
        tau = arm.inverse_dynamics(q[k], qd[k], qdd[k], load_kg)
        # a joint resting on its limit (e.g. the extended elbow: olecranon in its fossa) gets
        # from bone and ligaments whatever torque holds it there; muscles supply the rest
        at_lo, at_hi = q[k] <= lo + 1e-9, q[k] >= hi - 1e-9
        tau = np.where(at_lo, np.minimum(tau, 0.0), tau)
        torque[k] = np.where(at_hi, np.maximum(tau, 0.0), tau)
        sol = activations_for_torque(arm, q[k], torque[k], qd[k])
        act[k], res[k] = sol.activation, sol.reserve
    return MovementResult(t=t, q=q, torque=torque, activation=act, reserve=res)


__all__ = ["JOINT_NAMES", "MOVEMENTS", "MovementResult", "MovementSpec", "simulate_movement"]
