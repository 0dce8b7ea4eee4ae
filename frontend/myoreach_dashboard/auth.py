"""Clinician log-in for the dashboard: the API's accounts, password rules and throttling.

A clinician logs in with the same account as on the REST API, through the same
:class:`~myoreach.services.login.LoginGate` rules (argon2id; lock-out after repeated failures
decided before any hash; one check at a time per account; every attempt audited), an
inactive account refused, scopes from the role. While logged in, each tab re-checks the
account every few seconds (:meth:`ClinicianAuthenticator.still_authorized`): a deactivated,
demoted or logged-out account loses the tab at once, as its API tokens do.
:class:`ClientLogin` keeps one browser tab's log-in state and its idle clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from myoreach.services.access_settings import AccessSettings
from myoreach.services.accounts import (
    Account,
    AccountError,
    account_of,
    authorize,
    revoke_tokens,
    set_password,
)
from myoreach.services.login import LoginGate, LoginRefused

#: How often a logged-in tab re-checks its account (active, role, not revoked) [s].
AUTHORITY_CHECK_S = 2.0

#: Scopes the dashboard needs: reading patients and running sessions.
REQUIRED_SCOPES: tuple[str, ...] = ("read", "write")


@dataclass(frozen=True)
class Clinician:
    """A logged-in account: database id, user name, role, granted API scopes, and the
    account's token version when it logged in (a later change revokes the log-in)."""

    id: int
    username: str
    role: str
    scopes: tuple[str, ...]
    token_version: int = 0

    @classmethod
    def of(cls, account: Account) -> Clinician:
        """The log-in of ``account`` as the database says now."""
        return cls(
            account.id, account.username, account.role, account.scopes, account.token_version
        )


class ClinicianAuthenticator:
    """Checks dashboard log-ins against the users table with the API's rules.

    Args:
        session_factory: database sessions.
        settings: the API settings (argon2 cost, log-in limits).
        gate: the log-in gate to use (default: one of its own with ``settings``' limits).
    """

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        settings: AccessSettings,
        gate: LoginGate | None = None,
    ) -> None:
        self._factory = session_factory
        self.gate = gate or LoginGate(
            session_factory, settings.passwords(), settings.login_policy()
        )

    def authenticate(
        self, username: str, password: str, tab: str
    ) -> Clinician | LoginRefused | None:
        """The active account ``username`` if ``password`` matches, else None; a
        :class:`LoginRefused` when the attempt was not checked (locked out, another attempt
        running).

        ``tab`` identifies the browser tab (the client key beside the account). Unknown
        user, wrong password, inactive account and a role without the dashboard's scopes all
        give None, so the caller shows one message that does not say which it was.
        """
        outcome = self.gate.attempt(username, password, f"tab:{tab}", via="dashboard")
        if outcome is None or isinstance(outcome, LoginRefused):
            return outcome
        account = account_of(outcome)
        if not set(REQUIRED_SCOPES) <= set(account.scopes):
            return None
        return Clinician.of(account)

    def still_authorized(self, clinician: Clinician) -> Clinician | None:
        """The log-in as the database says now: ``None`` once the account was deactivated,
        logged out elsewhere, had its password or role changed, or lost the dashboard's
        scopes; else the clinician (with the current role's scopes)."""
        with self._factory() as db:
            account = authorize(db, clinician.id, clinician.token_version, clinician.scopes)
        if account is None or not set(REQUIRED_SCOPES) <= set(account.scopes):
            return None
        return Clinician.of(account)

    def change_own_password(
        self, clinician: Clinician, current: str, new: str, repeated: str, tab: str
    ) -> str | None:
        """The logged-in account changes its own password, as ``POST /auth/password`` does:
        the current one is checked like a log-in (throttled; a wrong one is a failed log-in),
        then every token and log-in of the account ends. Returns why it was not changed
        (``None``: changed)."""
        if new != repeated:
            return "The new password and its repetition differ."
        outcome = self.gate.attempt(clinician.username, current, f"tab:{tab}", via="dashboard")
        if isinstance(outcome, LoginRefused):
            return f"Too many attempts: try again in {outcome.retry_after_s} s."
        if outcome is None or outcome.id != clinician.id:
            return "The current password is wrong."
        try:
            with self._factory() as db:
                set_password(db, self.gate.passwords, clinician.id, new, clinician.username,
                             own=True)  # fmt: skip
        except AccountError as exc:
            return f"Not changed: {exc}."
        return None

    def log_out(self, clinician: Clinician) -> None:
        """An explicit log-out: every token and dashboard log-in of the account ends."""
        with self._factory() as db:
            revoke_tokens(db, clinician.id, clinician.username, "logout (dashboard)")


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
        self._last_check = clock()

    @property
    def logged_in(self) -> bool:
        """Whether a clinician is logged in on this tab."""
        return self.clinician is not None

    def log_in(self, clinician: Clinician) -> None:
        """Mark ``clinician`` as logged in; starts the idle clock."""
        self.clinician = clinician
        self._last_activity = self._last_check = self._clock()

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

    def check_due(self, period_s: float = AUTHORITY_CHECK_S) -> bool:
        """Whether the account should be checked again (every ``period_s`` [s] while logged
        in); True starts the next period."""
        now = self._clock()
        if not self.logged_in or now - self._last_check < period_s:
            return False
        self._last_check = now
        return True
