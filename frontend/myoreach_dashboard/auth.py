"""Clinician log-in for the dashboard: the API's users table and its argon2 hash rules.

A clinician logs in with the same account as on the REST API (``users`` table of
:mod:`myoreach.storage`): the password is checked against the stored argon2 hash, and an
inactive account is refused. :class:`ClientLogin` keeps one browser tab's log-in state and
its idle clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.storage.people import User

_HASHER = PasswordHasher()


@dataclass(frozen=True)
class Clinician:
    """A logged-in account: database id, user name and role (``clinician`` or ``admin``)."""

    id: int
    username: str
    role: str


def hash_password(password: str) -> str:
    """Argon2 hash of ``password`` (the API's default ``argon2.PasswordHasher`` parameters)."""
    if not password:
        raise ValueError("password must not be empty")
    return _HASHER.hash(password)


def authenticate(
    session_factory: sessionmaker[Session], username: str, password: str
) -> Clinician | None:
    """The active account ``username`` if ``password`` matches its hash, else None.

    Unknown user, wrong password, a malformed stored hash and an inactive account all give
    None, so the caller shows one message that does not reveal which it was.
    """
    if not username or not password:
        return None
    with session_factory() as db:
        user = db.scalars(select(User).where(User.username == username)).first()
        if user is None:
            # Spend the same time as a real check, so timing does not reveal unknown names.
            _HASHER.hash(password)
            return None
        try:
            _HASHER.verify(user.password_hash, password)
        except (VerificationError, InvalidHashError):
            return None
        if not user.active:
            return None
        return Clinician(id=user.id, username=user.username, role=user.role)


class ClientLogin:
    """Log-in state of one browser tab, with an idle timeout.

    Args:
        idle_timeout: Seconds without activity after which :meth:`expired` is True [s].
        clock: Monotonic clock [s] (injectable for tests).
    """

    def __init__(self, idle_timeout: float, clock: Callable[[], float] = time.monotonic) -> None:
        if idle_timeout <= 0:
            raise ValueError(f"idle_timeout must be > 0 s, got {idle_timeout}")
        self.idle_timeout = idle_timeout
        self._clock = clock
        self.clinician: Clinician | None = None
        self._last_activity = clock()

    @property
    def logged_in(self) -> bool:
        """Whether a clinician is logged in on this tab."""
        return self.clinician is not None

    def log_in(self, clinician: Clinician) -> None:
        """Mark ``clinician`` as logged in; starts the idle clock."""
        self.clinician = clinician
        self._last_activity = self._clock()

    def log_out(self) -> None:
        """Forget the clinician."""
        self.clinician = None

    def touch(self) -> None:
        """Record activity (any GUI interaction) now."""
        self._last_activity = self._clock()

    def idle_for(self) -> float:
        """Seconds since the last activity [s]."""
        return self._clock() - self._last_activity

    def expired(self) -> bool:
        """Whether a logged-in clinician has been idle for longer than the timeout."""
        return self.logged_in and self.idle_for() > self.idle_timeout
