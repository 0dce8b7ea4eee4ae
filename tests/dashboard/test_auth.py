"""Clinician log-in against the real users table (migrated SQLite) and the idle clock."""

from __future__ import annotations

from argon2 import PasswordHasher

from myoreach.storage import User
from myoreach_dashboard.auth import ClientLogin, authenticate, hash_password

from .conftest import CLINICIAN


def test_hash_is_argon2_and_verifies_with_the_library() -> None:
    h = hash_password("s3cret")
    assert h.startswith("$argon2id$")
    assert PasswordHasher().verify(h, "s3cret")


def test_correct_password_logs_in(session_factory) -> None:
    c = authenticate(session_factory, *CLINICIAN)
    assert c is not None
    assert c.username == CLINICIAN[0]
    assert c.role == "clinician"


def test_wrong_unknown_inactive_and_empty_are_refused(session_factory) -> None:
    assert authenticate(session_factory, CLINICIAN[0], "wrong") is None
    assert authenticate(session_factory, "nobody", CLINICIAN[1]) is None
    assert authenticate(session_factory, "retired", "pw") is None
    assert authenticate(session_factory, CLINICIAN[0], "") is None
    assert authenticate(session_factory, "", CLINICIAN[1]) is None


def test_malformed_stored_hash_is_refused_not_raised(session_factory) -> None:
    with session_factory() as db:
        db.add(User(username="broken", password_hash="not-a-hash"))
        db.commit()
    assert authenticate(session_factory, "broken", "not-a-hash") is None


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_idle_timeout_expires_only_when_logged_in_and_idle(session_factory) -> None:
    clock = FakeClock()
    login = ClientLogin(idle_timeout=60.0, clock=clock)
    clock.t += 1000.0
    assert not login.expired()  # nobody logged in: nothing to expire
    c = authenticate(session_factory, *CLINICIAN)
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
