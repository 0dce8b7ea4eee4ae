"""Simulated patient hand, coupled to the handle by a planar spring-damper (closed loop).

The hand point ``h`` moves where the patient intends to go at ``preferred_speed`` while being
pulled back toward the handle ``p`` (the patient holds on):
``dh/dt = preferred_speed * d + follow_gain * (p - h)``, with ``d`` the intended unit
direction (zero at rest). The force the hand exerts on the handle is
``F = stiffness (h - p) + damping (dh/dt - dp/dt)`` [N], so the F/T sensor sees a real
interaction force: positive along ``d`` when the robot lags the patient, negative when it
runs ahead. In open loop (isometric) the patient grips a fixed handle and exerts no force on
the robot; use :meth:`SimulatedHand.release`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HandConfig:
    """Spring-damper coupling and patient behaviour."""

    stiffness: float = 300.0
    """Hand-handle coupling stiffness [N/m]."""
    damping: float = 5.0
    """Hand-handle coupling damping [N s/m]."""
    preferred_speed: float = 0.08
    """Speed the patient moves at when free [m/s]."""
    follow_gain: float = 5.0
    """How fast the hand falls back to the handle [1/s]."""


class SimulatedHand:
    """Planar hand model; :meth:`step` returns its force on the handle (2,) [N]."""

    def __init__(self, config: HandConfig | None = None) -> None:
        self.config = config or HandConfig()
        self.position = np.zeros(2)
        self.velocity = np.zeros(2)
        self.direction = np.zeros(2)
        self.engaged = False

    def grip(self, handle_xy: np.ndarray) -> None:
        """Take hold of the handle at ``handle_xy`` (2,) [m], at rest."""
        self.position = np.array(handle_xy, dtype=float)
        self.velocity = np.zeros(2)
        self.engaged = True

    def release(self) -> None:
        """Let go: no more force on the handle."""
        self.engaged = False
        self.velocity = np.zeros(2)

    def set_direction(self, direction: np.ndarray) -> None:
        """Where the patient intends to go: unit vector (2,), or zeros for rest."""
        d = np.asarray(direction, dtype=float)
        if d.shape != (2,) or not np.all(np.isfinite(d)):
            raise ValueError(f"hand direction must be a finite (2,) vector, got {d!r}")
        self.direction = d

    def step(self, dt: float, handle_xy: np.ndarray, handle_v_xy: np.ndarray) -> np.ndarray:
        """Advance the hand by ``dt`` [s]; force on the handle (2,) [N]."""
        if not self.engaged:
            return np.zeros(2)
        cfg = self.config
        self.velocity = cfg.preferred_speed * self.direction + cfg.follow_gain * (
            handle_xy - self.position
        )
        self.position = self.position + self.velocity * dt
        return cfg.stiffness * (self.position - handle_xy) + cfg.damping * (
            self.velocity - handle_v_xy
        )
