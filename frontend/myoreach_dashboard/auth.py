"""Clinician log-in for the dashboard: the API's accounts, password rules and throttling.

A clinician logs in with the same account as on the REST API: the ``users`` table of
:mod:`myoreach.storage`, checked with the API's :class:`~myoreach.api.security.Passwords`
(argon2id; an unknown user costs one verification too), an inactive account refused, scopes
from the role (:func:`~myoreach.api.security.grant_scopes`), repeated failures slowed down by
the API's :class:`~myoreach.api.security.LoginThrottle`, and every attempt written to the
audit log. :class:`ClientLogin` keeps one browser tab's log-in state and its idle clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.api.security import LoginThrottle, Passwords, grant_scopes
from myoreach.api.settings import ApiSettings
from myoreach.services.audit import record_audit
from myoreach.storage import User

#: Scopes the dashboard needs: reading patients and running sessions.
REQUIRED_SCOPES: tuple[str, ...] = ("read", "write")


@dataclass(frozen=True)
class Clinician:
    """A logged-in account: database id, user name, role and granted API scopes."""

    id: int
    username: str
    role: str
    scopes: tuple[str, ...]


class ClinicianAuthenticator:
    """Checks dashboard log-ins against the users table with the API's rules.

    Args:
        session_factory: database sessions.
        settings: the API settings (argon2 cost, login throttling).
        sleep: how a throttling delay is waited [s] (injectable for tests).
    """

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        settings: ApiSettings,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self._factory = session_factory
        self.passwords = Passwords(
            settings.argon2_time_cost, settings.argon2_memory_kib, settings.argon2_parallelism
        )
        self.throttle = LoginThrottle(
            settings.login_free_failures, settings.login_delay_base_s, settings.login_delay_max_s
        )
        self._sleep = sleep

    def authenticate(self, username: str, password: str, tab: str) -> Clinician | None:
        """The active account ``username`` if ``password`` matches, else None.

        ``tab`` identifies the browser tab (throttling key beside the username). Unknown
        user, wrong password, inactive account and a role without the dashboard's scopes all
        give None, so the caller shows one message that does not say which it was.
        """
        keys = (f"user:{username}", f"client:{tab}")
        delay = self.throttle.delay_for(*keys)
        if delay > 0:
            self._sleep(delay)
        with self._factory() as db:
            user = db.scalar(select(User).where(User.username == username)) if username else None
            ok = self.passwords.verify(user.password_hash if user else None, password)
            scopes = grant_scopes(user.role, []) if user is not None else ()
            if not ok or user is None or not user.active or not set(REQUIRED_SCOPES) <= set(scopes):
                self.throttle.record_failure(*keys)
                record_audit(db, username[:64], "login_failed", "auth", {"via": "dashboard"})
                return None
            self.throttle.reset(*keys)
            record_audit(db, user.username, "login", "auth", {"via": "dashboard"})
            return Clinician(id=user.id, username=user.username, role=user.role, scopes=scopes)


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
