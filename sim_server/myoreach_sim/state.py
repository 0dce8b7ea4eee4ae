"""The robot state published at 125 Hz: a frozen snapshot with a JSON-ready ``as_dict``."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

STATE_HZ = 125.0
"""Rate at which the robot state is published (and logged by ``myoreach simulate``) [Hz]."""


@dataclass(frozen=True)
class RobotState:
    """Snapshot of the station. Positions in the robot base frame (= workspace frame), SI.

    Attributes:
        t: station clock [s].
        q: joint positions (6) [rad].
        q_dot: joint speeds (6) [rad/s].
        position: grip point (x, y, z) [m].
        velocity: grip point velocity (vx, vy, vz) [m/s].
        ft_force: gravity-compensated hand force on the handle (fx, fy, fz) [N], base frame.
        ft_torque: F/T torque at the sensor (tx, ty, tz) [N m], base frame.
        intent: current intent class 0..8 (0 while stale or stopped).
        intent_age: age of the last intent message [s] (inf if none yet).
        virtual_force: blended virtual force (fx, fy) [N].
        command_force: force fed to the PD, virtual (+ measured in closed loop) (fx, fy) [N].
        mode: ``"open-loop"`` or ``"closed-loop"``.
        limits: names of the safety limits that acted in the last control step, sorted.
        estop: emergency stop latched.
        protective_stop: protective (force) stop latched.
        stale: the last intent is older than the deadline.
    """

    t: float
    q: tuple[float, ...]
    q_dot: tuple[float, ...]
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    ft_force: tuple[float, float, float]
    ft_torque: tuple[float, float, float]
    intent: int
    intent_age: float
    virtual_force: tuple[float, float]
    command_force: tuple[float, float]
    mode: str
    limits: tuple[str, ...]
    estop: bool
    protective_stop: bool
    stale: bool

    @property
    def speed(self) -> float:
        """Planar handle speed [m/s]."""
        return float((self.velocity[0] ** 2 + self.velocity[1] ** 2) ** 0.5)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (lists, floats, str, bool); ``intent_age`` inf becomes None."""
        out = asdict(self)
        for key, value in out.items():
            if isinstance(value, tuple):
                out[key] = list(value)
        if out["intent_age"] == float("inf"):
            out["intent_age"] = None
        return out
