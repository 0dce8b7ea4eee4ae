"""The virtual patient: musculoskeletal arm, static optimisation, sEMG synthesis, behaviour.

Offline: :func:`synth_protocol` writes the paper's isometric protocol as recordings.
Live: :class:`VirtualPatient` (``set_robot_state``, ``generate``, ``intent``), optionally
driven by a person through :class:`ManualInput`. See ``docs/virtual_patient.md``.
"""

from __future__ import annotations

from myoreach.patient.activation_grid import GRID_CACHE, ActivationGrid, GridSpec
from myoreach.patient.arm_model import (
    JOINT_NAMES,
    MUSCLE_L0,
    ArmModel,
    ArmModelError,
    load_arm_model,
)
from myoreach.patient.emg_synth import EmgSynthesizer, SynthesisError, emg_amplitude
from myoreach.patient.ik import ArmPlacement, solve_hand_posture
from myoreach.patient.manual_input import ManualCommand, ManualInput, PatientInputError
from myoreach.patient.movements import MOVEMENTS, MovementResult, simulate_movement
from myoreach.patient.profiles import SessionProfile, SubjectProfile
from myoreach.patient.protocol import (
    FORCE_LEVELS,
    PHASE_SEQUENCE,
    REGION_HAND_XY,
    ProtocolSynthesizer,
    synth_protocol,
)
from myoreach.patient.static_opt import activations_for_torque, isometric_torque, solve_activations
from myoreach.patient.virtual_patient import BehaviourStyle, Intent, VirtualPatient

__all__ = [
    "FORCE_LEVELS",
    "GRID_CACHE",
    "JOINT_NAMES",
    "MOVEMENTS",
    "MUSCLE_L0",
    "PHASE_SEQUENCE",
    "REGION_HAND_XY",
    "ActivationGrid",
    "ArmModel",
    "ArmModelError",
    "ArmPlacement",
    "BehaviourStyle",
    "EmgSynthesizer",
    "GridSpec",
    "Intent",
    "ManualCommand",
    "ManualInput",
    "MovementResult",
    "PatientInputError",
    "ProtocolSynthesizer",
    "SessionProfile",
    "SubjectProfile",
    "SynthesisError",
    "VirtualPatient",
    "activations_for_torque",
    "emg_amplitude",
    "isometric_torque",
    "load_arm_model",
    "simulate_movement",
    "solve_activations",
    "solve_hand_posture",
    "synth_protocol",
]
