"""Shared pytest fixtures."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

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


@pytest.fixture
def migrated_factory(tmp_path: Path) -> Iterator[sessionmaker[Session]]:
    """Sessions on a fresh SQLite file in ``tmp_path``, migrated to the latest schema by
    Alembic (the way a station's database is made)."""
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    url = f"sqlite:///{tmp_path / 'migrated.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    yield make_session_factory(engine)
    engine.dispose()
