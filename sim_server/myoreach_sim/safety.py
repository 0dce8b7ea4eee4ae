"""Safety limits, enforced on the robot side after the controller.

:class:`SafetyLimiter` turns the controller's desired twist into the joint speeds sent to the
arm, applying in order: workspace box (the handle slows before an edge and never crosses it),
TCP speed limit, inverse Jacobian, joint speed limit, joint acceleration limit. Stops
(stale intent, protective stop, emergency stop) replace the command by zero joint speed,
reached at the stop deceleration. Every limit that acted in a step is reported by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from myoreach.tasks import DEFAULT_WORKSPACE, Workspace
from myoreach_sim.kinematics import solve_joint_speeds

# Names of the limits reported in the robot state.
LIMIT_WORKSPACE = "workspace"
LIMIT_TCP_SPEED = "tcp_speed"
LIMIT_JOINT_SPEED = "joint_speed"
LIMIT_JOINT_ACCEL = "joint_accel"
LIMIT_STALE_INTENT = "stale_intent"
LIMIT_FORCE = "force"
LIMIT_ESTOP = "estop"
LIMIT_HOLD = "hold"
LIMIT_SINGULARITY = "singularity"


@dataclass(frozen=True)
class SafetyConfig:
    """Safety limits (SI units)."""

    intent_deadline: float = 0.2
    """An intent older than this counts as rest and the arm stops [s]."""
    tcp_speed_limit: float = 0.25
    """Maximum handle speed [m/s]."""
    joint_speed_limit: float = 1.0
    """Maximum joint speed [rad/s] (UR5 hardware: 3.15)."""
    joint_accel_limit: float = 4.0
    """Maximum joint acceleration while moving [rad/s^2]."""
    stop_decel: float = 8.0
    """Joint deceleration of a stop [rad/s^2]."""
    force_limit: float = 40.0
    """Interaction force that triggers a protective stop [N]."""
    edge_margin: float = 0.03
    """Distance to a workspace edge where the handle starts to slow down [m]."""
    edge_speed_gain: float = 2.0
    """Allowed speed toward an edge per metre of remaining distance [1/s]."""
    tracking_margin: float = 0.02
    """Commands stay this fraction below the TCP and joint speed limits, so the servo's
    transient overshoot (< 0.5 %) keeps the measured speeds under the limits."""
    workspace: Workspace = DEFAULT_WORKSPACE

    def __post_init__(self) -> None:
        for name in (
            "intent_deadline",
            "tcp_speed_limit",
            "joint_speed_limit",
            "joint_accel_limit",
            "stop_decel",
            "force_limit",
            "edge_margin",
            "edge_speed_gain",
        ):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"safety limit {name} must be a positive number, got {value}")
        if not 0.0 <= self.tracking_margin < 0.5:
            raise ValueError(f"tracking_margin must be in [0, 0.5), got {self.tracking_margin}")


def limit_workspace_twist(
    xy: np.ndarray,
    v_xy: np.ndarray,
    workspace: Workspace,
    edge_margin: float,
    edge_speed_gain: float,
) -> tuple[np.ndarray, bool]:
    """Limit the planar velocity (2,) [m/s] so the handle at ``xy`` (2,) [m] stays inside.

    Toward an edge the speed is at most ``edge_speed_gain * distance`` once within
    ``edge_margin`` of it (zero at the edge); outside the box it may only move back in.
    Returns the limited velocity and whether it was changed.
    """
    lower = workspace.lower
    upper = workspace.upper
    return _limit_box(
        xy, v_xy, (lower[0], lower[1]), (upper[0], upper[1]), edge_margin, edge_speed_gain
    )


def _limit_box(
    xy: np.ndarray,
    v_xy: np.ndarray,
    lower: tuple[float, float],
    upper: tuple[float, float],
    edge_margin: float,
    edge_speed_gain: float,
) -> tuple[np.ndarray, bool]:
    v = [float(v_xy[0]), float(v_xy[1])]
    limited = False
    for axis in range(2):
        if v[axis] > 0.0:
            dist = upper[axis] - float(xy[axis])
        elif v[axis] < 0.0:
            dist = float(xy[axis]) - lower[axis]
        else:
            continue
        if dist < edge_margin:
            vmax = edge_speed_gain * max(dist, 0.0)
            if abs(v[axis]) > vmax:
                v[axis] = math.copysign(vmax, v[axis])
                limited = True
    return np.array(v), limited


@dataclass(frozen=True)
class LimitedCommand:
    """Joint speeds sent to the arm and the limits that acted."""

    q_dot: np.ndarray
    """Commanded joint speeds (6,) [rad/s]."""
    limits: frozenset[str]


class SafetyLimiter:
    """Stateful post-controller limiter (remembers the last command for the acceleration limit)."""

    def __init__(self, config: SafetyConfig, dt: float) -> None:
        self.config = config
        self.dt = dt
        self.q_dot_prev = np.zeros(6)
        lower, upper = config.workspace.lower, config.workspace.upper
        self._lower = (float(lower[0]), float(lower[1]))
        self._upper = (float(upper[0]), float(upper[1]))

    def reset(self) -> None:
        """Forget the last command (the arm is at rest)."""
        self.q_dot_prev = np.zeros(6)

    def _ramp(self, q_dot_target: np.ndarray, accel: float) -> tuple[np.ndarray, bool]:
        """Move from the last command toward ``q_dot_target`` at most ``accel`` [rad/s^2]."""
        delta = q_dot_target - self.q_dot_prev
        peak = float(abs(delta).max())
        step = accel * self.dt
        if peak <= step:
            return q_dot_target, False
        return self.q_dot_prev + delta * (step / peak), True

    def stop(self, reason: str) -> LimitedCommand:
        """Decelerate to zero joint speed at ``stop_decel``; ``reason`` is reported."""
        q_dot, _ = self._ramp(np.zeros(6), self.config.stop_decel)
        self.q_dot_prev = q_dot
        return LimitedCommand(q_dot, frozenset({reason}))

    def limit(self, twist: np.ndarray, xy: np.ndarray, jacobian: np.ndarray) -> LimitedCommand:
        """Joint speeds (6,) [rad/s] for the desired twist (6,), with every limit applied.

        Args:
            twist: desired grip twist ``[v (m/s), omega (rad/s)]`` from the controller.
            xy: current handle position in the plane (2,) [m].
            jacobian: grip frame Jacobian (6, 6) at the current joints.
        """
        cfg = self.config
        limits: set[str] = set()
        twist = np.array(twist, dtype=float)
        v_xy, hit = _limit_box(
            xy, twist[:2], self._lower, self._upper, cfg.edge_margin, cfg.edge_speed_gain
        )
        twist[:2] = v_xy
        if hit:
            limits.add(LIMIT_WORKSPACE)
        speed = math.sqrt(float(twist[:3] @ twist[:3]))
        tcp_max = cfg.tcp_speed_limit * (1.0 - cfg.tracking_margin)
        if speed > tcp_max:
            twist[:3] *= tcp_max / speed
            limits.add(LIMIT_TCP_SPEED)
        solution = solve_joint_speeds(jacobian, twist)
        if solution.damped:
            limits.add(LIMIT_SINGULARITY)
        q_dot = solution.q_dot
        peak = float(abs(q_dot).max())
        joint_max = cfg.joint_speed_limit * (1.0 - cfg.tracking_margin)
        if peak > joint_max:
            q_dot = q_dot * (joint_max / peak)
            limits.add(LIMIT_JOINT_SPEED)
        q_dot, hit = self._ramp(q_dot, cfg.joint_accel_limit)
        if hit:
            limits.add(LIMIT_JOINT_ACCEL)
        self.q_dot_prev = q_dot
        return LimitedCommand(q_dot, frozenset(limits))
