"""The paper's force-to-velocity controller (section 4.2, Algorithm 1, Eq. 15) at 500 Hz.

Per control step:

1. Virtual force: intent 0 (rest) gives none; intent k = 1..8 places a target point
   ``target_offset`` (30 mm) ahead of the handle in direction k (refreshed at every intent
   message) and pulls toward it with ``open_loop_force`` (4 N, isometric) or
   ``closed_loop_force`` (6.5 N, isotonic). Optionally (beyond the paper, off by default) the
   magnitude scales with the EMG intensity the host reports. The pass's speed factor
   (:mod:`myoreach.tasks.assistance`, 1 by default) multiplies it.
2. Intent changes are blended by Eq. 15 over ``blend_time`` T = 0.4 s:
   ``F = F_last * T_remaining / T + F_next * T_passed / T``.
3. Path guidance (beyond the paper, 0 by default): a spring of stiffness ``guidance ·
   GUIDANCE_STIFFNESS`` pulls the handle toward the guide point (the nearest point of the
   pass's path, set by the robot service), its force capped at ``GUIDANCE_FORCE_MAX``.
   Closed loop adds the measured, gravity-compensated interaction force of the hand (with a
   0.3 N dead band against sensor noise).
4. PD (Kp 0.15, Ki 0, Kd 0.5, per-step difference as in Algorithm 1) turns the planar force
   into a planar velocity: ``v = velocity_scale * (Kp F + Ki sum F + Kd (F - F_prev))``.
   ``velocity_scale`` = 0.125 m/s per N makes 4 N (open loop) 0.075 m/s and 6.5 N 0.12 m/s,
   in the clinically usual 0.05-0.1 m/s range.
5. The height and the torque channel hold the handle: a virtual spring torque
   ``k_theta * log(R_des R^T)`` [N m] through the same PD gives the angular velocity, and a
   height spring the vertical velocity.

The output is the desired twist ``[v, omega]`` of the grip frame, shape (6,); the safety layer
limits it and the inverse Jacobian turns it into joint speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from myoreach.tasks import DIRECTIONS
from myoreach.tasks.assistance import (
    GUIDANCE_FORCE_MAX,
    GUIDANCE_STIFFNESS,
    PassAssistance,
    check_pass_assistance,
)
from myoreach_sim.kinematics import orientation_error


class Mode(StrEnum):
    """Training mode: open loop (isometric, fixed grip) or closed loop (isotonic)."""

    OPEN_LOOP = "open-loop"
    CLOSED_LOOP = "closed-loop"


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and constants of the controller (defaults: the paper's values)."""

    open_loop_force: float = 4.0
    """Virtual force magnitude in open loop [N]."""
    closed_loop_force: float = 6.5
    """Virtual force magnitude in closed loop [N]."""
    target_offset: float = 0.03
    """Distance of the target point ahead of the handle [m]."""
    arrive_radius: float = 0.005
    """Within this distance of the target the virtual force tapers linearly to 0 [m]."""
    blend_time: float = 0.4
    """Eq. 15 smoothing duration T [s]."""
    kp: float = 0.15
    ki: float = 0.0
    kd: float = 0.5
    velocity_scale: float = 0.125
    """Cartesian speed per unit of PD output [m/s per N]."""
    force_deadband: float = 0.3
    """Measured interaction forces are shrunk by this much (0 below it) [N]: the F/T noise
    (0.05 N rms) alone would make the handle creep at rest in closed loop."""
    rotation_stiffness: float = 20.0
    """Virtual torsional spring holding the handle orientation [N m/rad]."""
    rotation_scale: float = 1.0
    """Angular speed per unit of torque PD output [rad/s per N m]."""
    height_gain: float = 4.0
    """Vertical velocity per metre of height error [1/s]."""
    proportional: bool = False
    """Scale the virtual force with the reported EMG intensity (beyond the paper)."""
    intensity_reference: float = 0.5
    """Intensity giving the nominal virtual force when ``proportional`` is on."""
    intensity_gain_max: float = 2.0
    """Upper bound of the intensity scale factor."""
    dt: float = 0.002
    """Control period [s] (500 Hz)."""


class VirtualForceBlender:
    """Eq. 15: linear cross-fade from the force before an intent change to the one after."""

    def __init__(self, blend_time: float) -> None:
        if not blend_time > 0.0:
            raise ValueError(f"blend_time must be > 0 s, got {blend_time}")
        self.blend_time = blend_time
        self._f_last = np.zeros(2)
        self._t_change = -np.inf
        self._current = np.zeros(2)

    def change(self, t: float) -> None:
        """Start a blend at time ``t`` [s] from the force output so far."""
        self._f_last = self._current.copy()
        self._t_change = t

    def reset(self) -> None:
        """Forget any blend and output (the next force starts from zero)."""
        self._f_last = np.zeros(2)
        self._t_change = -np.inf
        self._current = np.zeros(2)

    def __call__(self, t: float, f_next: np.ndarray) -> np.ndarray:
        """Blended force (2,) [N] at time ``t`` [s], given the new intent's force (2,) [N]."""
        passed = t - self._t_change
        if passed >= self.blend_time:  # no blend running: the new force as is
            self._current = np.asarray(f_next, dtype=float)
            return self._current
        w = max(passed, 0.0) / self.blend_time
        self._current = self._f_last * (1.0 - w) + np.asarray(f_next) * w
        return self._current


class ForceVelocityController:
    """Algorithm 1: virtual (+ measured) force -> PD -> desired twist of the grip frame."""

    def __init__(
        self,
        config: ControllerConfig,
        mode: Mode,
        rotation_desired: np.ndarray,
        height_desired: float,
    ) -> None:
        self.config = config
        self.mode = Mode(mode)
        self.rotation_desired = np.asarray(rotation_desired, dtype=float)
        self.height_desired = float(height_desired)
        self.blender = VirtualForceBlender(config.blend_time)
        self.intent = 0
        self.intensity: float | None = None
        self.target = np.zeros(2)
        self.assistance = PassAssistance()
        self.guide_point: tuple[float, float] | None = None
        self.guidance_force = np.zeros(2)
        self.virtual_force = np.zeros(2)
        self.total_force = np.zeros(2)
        self._f_prev = np.zeros(2)
        self._f_int = np.zeros(2)
        self._t_prev = (0.0, 0.0, 0.0)
        self._t_int = (0.0, 0.0, 0.0)

    @property
    def force_magnitude(self) -> float:
        """Nominal virtual force of the current mode [N]."""
        if self.mode is Mode.OPEN_LOOP:
            return self.config.open_loop_force
        return self.config.closed_loop_force

    def set_intent(self, t: float, cls: int, xy: np.ndarray, intensity: float | None) -> None:
        """New intent message at time ``t`` [s]: class 0..8, handle position ``xy`` (2,) [m]."""
        if cls != self.intent:
            self.blender.change(t)
        self.intent = cls
        self.intensity = intensity
        if cls != 0:
            self.target = np.asarray(xy, dtype=float) + self.config.target_offset * DIRECTIONS[cls]

    def set_assistance(self, guidance: float, speed: float) -> None:
        """The pass's path guidance (0..1) and speed factor (0.5..1.5).

        Raises:
            ValueError: a value outside its range (nothing is changed).
        """
        self.assistance = check_pass_assistance(guidance, speed)

    def set_guide_point(self, xy: tuple[float, float] | None) -> None:
        """The point of the path the guidance pulls toward [m] (``None``: no guidance)."""
        if xy is None:
            self.guide_point = None
            return
        x, y = float(xy[0]), float(xy[1])
        self.guide_point = (x, y) if math.isfinite(x) and math.isfinite(y) else None

    def reset(self) -> None:
        """Back to rest with no force history (after a stop)."""
        self.blender.reset()
        self.intent = 0
        self.guide_point = None
        self.guidance_force = np.zeros(2)
        self.virtual_force = np.zeros(2)
        self.total_force = np.zeros(2)
        self._f_prev = np.zeros(2)
        self._f_int = np.zeros(2)
        self._t_prev = (0.0, 0.0, 0.0)
        self._t_int = (0.0, 0.0, 0.0)

    def _intent_force(self, xy: np.ndarray) -> np.ndarray:
        """Unblended virtual force of the current intent (2,) [N]."""
        if self.intent == 0:
            return np.zeros(2)
        delta = self.target - xy
        dist = math.hypot(float(delta[0]), float(delta[1]))
        if dist < 1e-9:
            return np.zeros(2)
        magnitude = (
            self.force_magnitude
            * self.assistance.speed
            * min(1.0, dist / self.config.arrive_radius)
        )
        if self.config.proportional and self.intensity is not None:
            scale = self.intensity / self.config.intensity_reference
            magnitude *= min(max(scale, 0.0), self.config.intensity_gain_max)
        return magnitude * delta / dist

    def _guidance(self, x: float, y: float) -> tuple[float, float]:
        """Guidance force (x, y) [N] at the handle ``(x, y)`` [m] (also kept in
        ``guidance_force``)."""
        g = self.assistance.guidance
        if self.guide_point is None or g <= 0.0:
            if self.guidance_force.any():
                self.guidance_force = np.zeros(2)
            return 0.0, 0.0
        dx, dy = self.guide_point[0] - x, self.guide_point[1] - y
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            self.guidance_force = np.zeros(2)
            return 0.0, 0.0
        magnitude = min(g * GUIDANCE_STIFFNESS * dist, GUIDANCE_FORCE_MAX)
        gx, gy = magnitude * dx / dist, magnitude * dy / dist
        self.guidance_force = np.array([gx, gy])
        return gx, gy

    def step(
        self,
        t: float,
        position: np.ndarray,
        rotation: np.ndarray,
        interaction_force: np.ndarray,
    ) -> np.ndarray:
        """Desired twist (6,) ``[v (m/s), omega (rad/s)]`` of the grip frame at time ``t`` [s].

        Args:
            position: grip position (3,) [m], base frame.
            rotation: grip orientation (3, 3).
            interaction_force: gravity-compensated force of the hand on the handle (3,) [N],
                base frame; used in closed loop only.
        """
        cfg = self.config
        xy = position[:2]
        self.virtual_force = self.blender(t, self._intent_force(xy))
        fx = float(self.virtual_force[0])
        fy = float(self.virtual_force[1])
        gx, gy = self._guidance(float(xy[0]), float(xy[1]))
        fx += gx
        fy += gy
        if self.mode is Mode.CLOSED_LOOP:
            hx, hy = float(interaction_force[0]), float(interaction_force[1])
            norm = math.hypot(hx, hy)
            if norm > cfg.force_deadband:
                shrink = (norm - cfg.force_deadband) / norm
                fx += hx * shrink
                fy += hy * shrink
        # Plain floats: this runs at 500 Hz and numpy's per-call cost dominates for 2-vectors.
        px, py = float(self._f_prev[0]), float(self._f_prev[1])
        ix, iy = float(self._f_int[0]) + fx, float(self._f_int[1]) + fy
        ux = cfg.kp * fx + cfg.ki * ix + cfg.kd * (fx - px)
        uy = cfg.kp * fy + cfg.ki * iy + cfg.kd * (fy - py)
        self.total_force = np.array([fx, fy])
        self._f_prev = self.total_force
        self._f_int = np.array([ix, iy])
        k_theta = cfg.rotation_stiffness
        tx, ty, tz = (
            k_theta * e for e in orientation_error(rotation, self.rotation_desired).tolist()
        )
        jx, jy, jz = self._t_int
        jx, jy, jz = jx + tx, jy + ty, jz + tz
        qx, qy, qz = self._t_prev
        self._t_int = (jx, jy, jz)
        self._t_prev = (tx, ty, tz)
        rs = cfg.rotation_scale
        vs = cfg.velocity_scale
        return np.array(
            [
                vs * ux,
                vs * uy,
                cfg.height_gain * (self.height_desired - float(position[2])),
                rs * (cfg.kp * tx + cfg.ki * jx + cfg.kd * (tx - qx)),
                rs * (cfg.kp * ty + cfg.ki * jy + cfg.kd * (ty - qy)),
                rs * (cfg.kp * tz + cfg.ki * jz + cfg.kd * (tz - qz)),
            ]
        )
