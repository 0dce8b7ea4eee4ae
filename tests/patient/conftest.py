"""Fixtures shared by the virtual-patient tests (the arm and its activation grid, built once)."""

from __future__ import annotations

import pytest

from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.arm_model import ArmModel, load_arm_model


@pytest.fixture(scope="session")
def arm() -> ArmModel:
    """The compiled, calibrated arm model."""
    return load_arm_model()


@pytest.fixture(scope="session")
def grid() -> ActivationGrid:
    """The default isometric activation grid (about 1.5 s to build)."""
    return ActivationGrid.build(load_arm_model())
