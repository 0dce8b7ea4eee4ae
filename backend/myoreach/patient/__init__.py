"""The virtual patient: musculoskeletal arm, static optimisation, sEMG synthesis, behaviour.

Public names are re-exported from the submodules that define them.
"""

from __future__ import annotations

from myoreach.patient.arm_model import MUSCLE_L0, ArmModel, ArmModelError, load_arm_model

__all__ = ["MUSCLE_L0", "ArmModel", "ArmModelError", "load_arm_model"]
