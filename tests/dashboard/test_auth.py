"""Clinician log-in with the API's rules, against the real users table (migrated SQLite)."""

from __future__ import annotations

import pytest

from myoreach.services.accounts import update_account
from myoreach.services.login import LoginGate, LoginRefused
from myoreach.services.passwords import hash_password
from myoreach.storage import AuditEntry, User
from myoreach_dashboard.auth import ClientLogin, Clinician, ClinicianAuthenticator
from myoreach_dashboard.settings import DashboardSettings

from .conftest import CLINICIAN


@pytest.fixture
def settings(tmp_path) -> DashboardSettings:
    # Cheap argon2 cost for new hashes in tests; stored hashes carry their own cost.
    return DashboardSettings(
        data_dir=tmp_path,
        argon2_time_cost=1,
        argon2_memory_kib=64,
        argon2_parallelism=1,
        login_free_failures=2,
        login_lockout_base_s=0.5,
        login_lockout_max_s=4.0,
    )


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def auth(session_factory, settings, clock) -> tuple[ClinicianAuthenticator, LoginGate]:
    gate = LoginGate(session_factory, settings.passwords(), settings.login_policy(), clock)
    return ClinicianAuthenticator(session_factory, settings, gate=gate), gate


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


def test_repeated_failures_lock_the_account_out_then_success_clears(auth, clock) -> None:
    a, gate = auth
    for _ in range(2):
        assert a.authenticate(CLINICIAN[0], "wrong", tab="t") is None
    checks = gate.checks
    # Free failures 2: locked for 0.5 s after the 2nd, the right password is not even checked
    refused = a.authenticate(*CLINICIAN, tab="other-tab")
    assert refused == LoginRefused("locked", 1) and gate.checks == checks
    assert a.authenticate("someone_else", "x", tab="other-tab") is None  # not locked
    clock.t += 0.6
    c = a.authenticate(*CLINICIAN, tab="t")
    assert isinstance(c, Clinician)
    assert gate.failures(f"user:{CLINICIAN[0]}") == 0


def test_a_log_in_ends_when_the_account_changes_or_logs_out(auth, session_factory) -> None:
    """Live authority: the tab's log-in is re-checked against the account as it is now."""
    a, _ = auth
    c = a.authenticate(*CLINICIAN, tab="t")
    assert isinstance(c, Clinician)
    assert a.still_authorized(c) == c
    other = a.authenticate(*CLINICIAN, tab="t2")  # a second tab of the same account
    assert isinstance(other, Clinician)
    a.log_out(c)  # an explicit log-out in one tab
    assert a.still_authorized(c) is None and a.still_authorized(other) is None
    again = a.authenticate(*CLINICIAN, tab="t")
    assert isinstance(again, Clinician) and again.token_version == c.token_version + 1
    with session_factory() as db:
        update_account(db, again.id, "test", active=False)
    assert a.still_authorized(again) is None
    assert a.authenticate(*CLINICIAN, tab="t") is None  # inactive: refused like a bad password
    with session_factory() as db:
        update_account(db, again.id, "test", active=True)


def test_a_clinician_changes_their_own_password_and_logs_in_again(auth, session_factory) -> None:
    a, gate = auth
    c = a.authenticate(*CLINICIAN, tab="t")
    assert isinstance(c, Clinician)
    new = "a-new-password-42"
    assert a.change_own_password(c, CLINICIAN[1], new, "typo", "t") == (
        "The new password and its repetition differ.")  # fmt: skip
    assert a.change_own_password(c, CLINICIAN[1], "short", "short", "t").startswith(
        "Not changed: password must have at least")  # fmt: skip
    assert a.change_own_password(c, "wrong", new, new, "t") == "The current password is wrong."
    assert gate.failures(f"user:{CLINICIAN[0]}") == 1  # a wrong one is a failed log-in
    assert a.still_authorized(c) == c  # nothing changed so far
    assert a.change_own_password(c, CLINICIAN[1], new, new, "t") is None
    assert a.still_authorized(c) is None  # every log-in of the account ends
    assert a.authenticate(*CLINICIAN, tab="t") is None  # the old password is gone
    assert isinstance(a.authenticate(CLINICIAN[0], new, tab="t"), Clinician)
    with session_factory() as db:
        actions = [e.action for e in db.query(AuditEntry).order_by(AuditEntry.id)]
    assert actions.count("password_change") == 1


def test_the_tab_rechecks_its_account_every_few_seconds(clock) -> None:
    login = ClientLogin(idle_timeout=600.0, clock=clock)
    assert not login.check_due(2.0)  # nobody logged in
    login.log_in(Clinician(1, "x", "clinician", ("read", "write")))
    assert not login.check_due(2.0)
    clock.t += 2.5
    assert login.check_due(2.0) and not login.check_due(2.0)  # once per period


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


def test_idle_timeout_expires_only_when_logged_in_and_idle(auth, clock) -> None:
    login = ClientLogin(idle_timeout=60.0, clock=clock)
    clock.t += 1000.0
    assert not login.expired()  # nobody logged in: nothing to expire
    c = auth[0].authenticate(*CLINICIAN, tab="t")
    assert isinstance(c, Clinician)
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
