"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def contraction_intensity_dir() -> Path:
    """The real ContractionIntensity dataset shipped beside the repository (``../shared``)."""
    d = SHARED / "datasets" / "contraction_intensity"
    if not (d / "S1.npz").exists():
        pytest.fail(f"real dataset not found at {d}")
    return d
