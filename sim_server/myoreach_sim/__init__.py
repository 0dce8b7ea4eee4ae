"""MyoReach robot side: MuJoCo UR5 station, kinematics, the paper's controller, safety.

The names below are imported on first use (PEP 562), so ``import myoreach_sim.cli`` (the
``myoreach`` command's start-up) does not load MuJoCo and Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from myoreach_sim.controller import ControllerConfig, ForceVelocityController, Mode
    from myoreach_sim.hand import HandConfig, SimulatedHand
    from myoreach_sim.kinematics import HandleKinematics, solve_joint_speeds
    from myoreach_sim.safety import SafetyConfig, SafetyLimiter
    from myoreach_sim.state import STATE_HZ, RobotState
    from myoreach_sim.station import CONTROL_DT, InvalidCommandError, RobotStation, StationConfig

_MODULE_OF: dict[str, str] = {
    "ControllerConfig": "controller",
    "ForceVelocityController": "controller",
    "Mode": "controller",
    "HandConfig": "hand",
    "SimulatedHand": "hand",
    "HandleKinematics": "kinematics",
    "solve_joint_speeds": "kinematics",
    "SafetyConfig": "safety",
    "SafetyLimiter": "safety",
    "STATE_HZ": "state",
    "RobotState": "state",
    "CONTROL_DT": "station",
    "InvalidCommandError": "station",
    "RobotStation": "station",
    "StationConfig": "station",
}

__all__ = [
    "CONTROL_DT",
    "STATE_HZ",
    "ControllerConfig",
    "ForceVelocityController",
    "HandConfig",
    "HandleKinematics",
    "InvalidCommandError",
    "Mode",
    "RobotState",
    "RobotStation",
    "SafetyConfig",
    "SafetyLimiter",
    "SimulatedHand",
    "StationConfig",
    "solve_joint_speeds",
]


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'myoreach_sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"myoreach_sim.{module}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value
