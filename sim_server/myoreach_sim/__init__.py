"""MyoReach robot side: MuJoCo UR5 station, kinematics, the paper's controller, safety."""

from myoreach_sim.controller import ControllerConfig, ForceVelocityController, Mode
from myoreach_sim.hand import HandConfig, SimulatedHand
from myoreach_sim.kinematics import HandleKinematics, solve_joint_speeds
from myoreach_sim.safety import SafetyConfig, SafetyLimiter
from myoreach_sim.state import STATE_HZ, RobotState
from myoreach_sim.station import CONTROL_DT, InvalidCommandError, RobotStation, StationConfig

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
