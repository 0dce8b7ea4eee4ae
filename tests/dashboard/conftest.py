"""Fixtures of the dashboard tests: a migrated SQLite file with one clinician, the app, Chromium."""

from __future__ import annotations

import shutil
import socket
from collections.abc import Iterator
from datetime import date
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from myoreach.services.consents import ConsentFields
from myoreach.services.passwords import hash_password
from myoreach.storage import User, make_engine, make_session_factory, upgrade_database

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
CLINICIAN = ("dr_ada", "correct horse battery")
#: The treatment consent the tests' patients gave (a session needs one).
CONSENT = ConsentFields(date(2026, 1, 5), ("treatment", "data_export"))
CLINICIAN_ID = 1
"""The account id of :data:`CLINICIAN` (the first account): pass it as a patient's creator
to put the patient on the clinician's care team."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def _template_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Migrated once per run (Alembic), with the clinician :data:`CLINICIAN` and an inactive one."""
    path = tmp_path_factory.mktemp("dashboard_db") / "template.db"
    url = f"sqlite:///{path}"
    upgrade_database(url)
    engine = make_engine(url)
    with make_session_factory(engine)() as db:
        db.add(User(username=CLINICIAN[0], password_hash=hash_password(CLINICIAN[1])))
        db.commit()
        db.add(User(username="retired", password_hash=hash_password("pw"), active=False))
        db.commit()
        assert db.query(User).filter_by(username=CLINICIAN[0]).one().id == CLINICIAN_ID
    engine.dispose()  # closing the last connection checkpoints the WAL into the file
    return path


@pytest.fixture
def db_url(_template_db: Path, tmp_path: Path) -> str:
    """A fresh copy of the template database for one test."""
    path = tmp_path / "dash.db"
    shutil.copyfile(_template_db, path)
    return f"sqlite:///{path}"


@pytest.fixture
def session_factory(db_url: str) -> sessionmaker[Session]:
    """Sessions on :func:`db_url`."""
    return make_session_factory(make_engine(db_url))


@pytest.fixture(scope="session")
def grid(tmp_path_factory: pytest.TempPathFactory) -> object:
    """The virtual patient's activation grid, built once per run (cached like the app does)."""
    from myoreach_dashboard.patient_emg import load_grid

    return load_grid(tmp_path_factory.mktemp("dashboard_data"))


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """``test-artifacts/dashboard/`` (gitignored): screenshots of the browser tests."""
    d = Path(__file__).resolve().parents[2] / "test-artifacts" / "dashboard"
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def chromium() -> Iterator[object]:
    """Headless Debian Chromium driven by Playwright; FAILS (never skips) when it is missing."""
    if not CHROMIUM.exists():
        pytest.fail(
            f"{CHROMIUM} not found: install Debian's chromium "
            "(apt-get install -y chromium chromium-driver) to run the browser tests"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield browser
        browser.close()
