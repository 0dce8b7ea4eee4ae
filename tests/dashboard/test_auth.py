"""Clinician log-in with the API's rules, against the real users table (migrated SQLite)."""

from __future__ import annotations

import pytest

from myoreach.api.security import hash_password
from myoreach.storage import AuditEntry, User
from myoreach_dashboard.auth import ClientLogin, ClinicianAuthenticator
from myoreach_dashboard.settings import DashboardSettings

from .conftest import CLINICIAN


class Sleeps:
    def __init__(self) -> None:
        self.calls: list[float] = []

    def __call__(self, s: float) -> None:
        self.calls.append(s)


@pytest.fixture
def settings(tmp_path) -> DashboardSettings:
    # Cheap argon2 cost for new hashes in tests; stored hashes carry their own cost.
    return DashboardSettings(
        data_dir=tmp_path,
        argon2_time_cost=1,
        argon2_memory_kib=64,
        argon2_parallelism=1,
        login_free_failures=2,
        login_delay_base_s=0.5,
        login_delay_max_s=4.0,
    )


@pytest.fixture
def auth(session_factory, settings) -> tuple[ClinicianAuthenticator, Sleeps]:
    sleeps = Sleeps()
    return ClinicianAuthenticator(session_factory, settings, sleep=sleeps), sleeps


def test_correct_password_logs_in_with_the_role_scopes(auth, session_factory) -> None:
    a, _ = auth
    c = a.authenticate(*CLINICIAN, tab="t1")
    assert c is not None
    assert (c.username, c.role, c.scopes) == (
        CLINICIAN[0],
        "clinician",
        ("read", "write", "export"),
    )
    with session_factory() as db:
        actions = [(e.actor, e.action, e.target) for e in db.query(AuditEntry).all()]
    assert actions == [(CLINICIAN[0], "login", "auth")]


def test_wrong_unknown_inactive_and_empty_are_refused(auth, session_factory) -> None:
    a, _ = auth
    assert a.authenticate(CLINICIAN[0], "wrong", tab="t") is None
    assert a.authenticate("nobody", CLINICIAN[1], tab="t") is None
    assert a.authenticate("retired", "pw", tab="t") is None
    assert a.authenticate(CLINICIAN[0], "", tab="t") is None
    assert a.authenticate("", CLINICIAN[1], tab="t") is None
    with session_factory() as db:
        assert db.query(AuditEntry).filter_by(action="login_failed").count() == 5


def test_malformed_stored_hash_is_refused_not_raised(auth, session_factory) -> None:
    with session_factory() as db:
        db.add(User(username="broken", password_hash="not-a-hash"))
        db.commit()
    assert auth[0].authenticate("broken", "not-a-hash", tab="t") is None


def test_repeated_failures_are_slowed_down_then_reset_by_success(auth) -> None:
    a, sleeps = auth
    for _ in range(4):
        assert a.authenticate(CLINICIAN[0], "wrong", tab="t") is None
    # Free failures 2: the 3rd attempt waits 0.5 s·2^0, the 4th 0.5 s·2^1.
    assert sleeps.calls == [0.5, 1.0]
    assert a.authenticate(*CLINICIAN, tab="t") is not None
    assert sleeps.calls == [0.5, 1.0, 2.0]
    assert a.throttle.failures(f"user:{CLINICIAN[0]}") == 0


def test_hash_rules_are_the_apis(auth, session_factory) -> None:
    with session_factory() as db:
        db.add(User(username="new", password_hash=hash_password("pw2")))
        db.commit()
    assert auth[0].authenticate("new", "pw2", tab="t") is not None


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_idle_timeout_expires_only_when_logged_in_and_idle(auth) -> None:
    clock = FakeClock()
    login = ClientLogin(idle_timeout=60.0, clock=clock)
    clock.t += 1000.0
    assert not login.expired()  # nobody logged in: nothing to expire
    c = auth[0].authenticate(*CLINICIAN, tab="t")
    assert c is not None
    login.log_in(c)
    clock.t += 59.0
    assert not login.expired()
    login.touch()
    clock.t += 59.0
    assert not login.expired()
    clock.t += 2.0
    assert login.idle_for() == 61.0
    assert login.expired()
    login.log_out()
    assert not login.logged_in and not login.expired()
    with pytest.raises(ValueError, match="idle_timeout"):
        ClientLogin(idle_timeout=0.0)
