"""First-start admin account and account creation rules (real SQLite file)."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from sqlalchemy import select

from myoreach.api.accounts import FIRST_ADMIN_PASSWORD_FILE, ensure_first_admin
from myoreach.api.settings import ApiSettings
from myoreach.services.accounts import AccountError, create_account
from myoreach.storage import AuditEntry, User, make_engine, make_session_factory, upgrade_database


@pytest.fixture()
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ApiSettings:
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    # Cheap hashes: the rules under test do not depend on the cost.
    monkeypatch.setenv("MYOREACH_ARGON2_TIME_COST", "1")
    monkeypatch.setenv("MYOREACH_ARGON2_MEMORY_KIB", "64")
    monkeypatch.setenv("MYOREACH_ARGON2_PARALLELISM", "1")
    s = ApiSettings()
    upgrade_database(s.database_url)
    return s


def test_first_admin_created_once_with_private_password_file(settings: ApiSettings):
    engine = make_engine(settings.database_url)
    with make_session_factory(engine)() as db:
        password = ensure_first_admin(db, settings)
        assert password is not None and len(password) >= 16
        path = settings.data_dir / FIRST_ADMIN_PASSWORD_FILE
        assert path.read_text().strip() == password
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        admin = db.scalar(select(User).where(User.username == "admin"))
        assert admin is not None and admin.role == "admin"
        assert settings.passwords().verify(admin.password_hash, password)
        assert password not in admin.password_hash
        # Second start: accounts exist, nothing changes.
        assert ensure_first_admin(db, settings) is None
        assert db.scalar(select(User).where(User.username == "admin")).password_hash == (
            admin.password_hash
        )
        actions = db.scalars(select(AuditEntry.action)).all()
        assert actions.count("account_create") == 1
    engine.dispose()


def test_no_first_admin_when_a_clinician_exists(settings: ApiSettings):
    engine = make_engine(settings.database_url)
    with make_session_factory(engine)() as db:
        create_account(db, settings.passwords(), "dr_ada", "clinician", "x" * 12, "test")
        assert ensure_first_admin(db, settings) is None
        assert not (settings.data_dir / FIRST_ADMIN_PASSWORD_FILE).exists()
    engine.dispose()


@pytest.mark.parametrize(
    ("username", "role", "password", "message"),
    [
        ("ab", "clinician", "x" * 12, "username"),
        ("dr ada", "clinician", "x" * 12, "username"),
        ("dr_ada", "nurse", "x" * 12, "role"),
        ("dr_ada", "clinician", "short", "at least"),
    ],
)
def test_invalid_accounts_are_refused_and_nothing_written(
    settings: ApiSettings, username: str, role: str, password: str, message: str
):
    engine = make_engine(settings.database_url)
    with make_session_factory(engine)() as db:
        with pytest.raises(AccountError, match=message):
            create_account(db, settings.passwords(), username, role, password, "test")
        assert db.scalars(select(User)).all() == []
        assert db.scalars(select(AuditEntry)).all() == []
    engine.dispose()


def test_duplicate_username_refused(settings: ApiSettings):
    engine = make_engine(settings.database_url)
    with make_session_factory(engine)() as db:
        pw = settings.passwords()
        create_account(db, pw, "dr_ada", "clinician", "x" * 12, "test")
        with pytest.raises(AccountError, match="already exists"):
            create_account(db, pw, "dr_ada", "admin", "y" * 12, "test")
        assert len(db.scalars(select(User)).all()) == 1
    engine.dispose()
