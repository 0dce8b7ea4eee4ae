"""Log-in: password checks with a throttle decided before any hash is computed.

One :class:`LoginGate` serves the REST API and the dashboard. Each attempt names an account
(the user name typed) and a client (an address, a browser tab). Before a password is hashed:

1. **Lock-out.** After ``free_failures`` consecutive failures of an account (or
   ``client_free_failures`` of a client), further attempts are refused without a check for
   ``base_s · 2^(n − free)`` seconds after the last failure, capped at ``max_s``. A success
   clears the account's count; a client's count is only forgotten ``forget_s`` after its
   last failure (a valid account of one's own cannot wash a guessing client clean).
2. **One at a time.** While an attempt for an account is being checked, another for the same
   account is refused, and a client has at most ``client_in_flight`` checks running: parallel
   guesses do not multiply the rate, and one client cannot take every hashing slot.
3. **Bounded hashing.** At most ``max_hashes`` argon2 checks run at once (each holds the
   hash's memory, 64 MiB by default); an attempt that finds them all taken waits up to
   ``hash_wait_s`` and is then refused as busy.

An account's failures are kept in the database (``login_failures``): every process that
checks passwords (the API, the dashboard) reads and counts the same ones, so they hold one
budget and one lock-out, which a restart does not clear. A client's failures and the checks in
flight are the process's own: a client (a TCP peer as one server sees it, a browser tab) is
only known there, and the one-at-a-time rule holds per process.

A refused attempt costs no hash and does not count as a failure; the caller answers it with
"try again in N s" (HTTP 429 with ``Retry-After``). Another account logging in from another
client is never refused and never waits for someone else's lock-out.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import delete, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from myoreach.services.audit import record_audit
from myoreach.services.passwords import Passwords
from myoreach.storage import LoginFailure, User

MAX_KEY_LEN = 128
"""Longest account or client key remembered [characters] (longer names are cut)."""


@dataclass(frozen=True)
class LoginRefused:
    """An attempt refused before its password was checked.

    Attributes:
        reason: ``locked`` (too many failures), ``in_progress`` (another attempt for the
            account or from the client is being checked) or ``busy`` (no hashing slot).
        retry_after_s: when to try again [s] (≥ 1).
    """

    reason: str
    retry_after_s: int


@dataclass(frozen=True)
class LoginPolicy:
    """Limits of a :class:`LoginGate` (see the module's description).

    Attributes:
        free_failures: failures of one account before it is locked out.
        client_free_failures: failures from one client before it is locked out.
        base_s: first lock-out [s]; doubles with each further failure.
        max_s: longest lock-out [s].
        forget_s: a client's failures are forgotten this long after its last [s].
        client_in_flight: checks one client may have running at once.
        max_hashes: password checks running at once, over all clients.
        hash_wait_s: how long an attempt waits for a hashing slot [s].
    """

    free_failures: int = 5
    client_free_failures: int = 20
    base_s: float = 1.0
    max_s: float = 300.0
    forget_s: float = 900.0
    client_in_flight: int = 2
    max_hashes: int = 4
    hash_wait_s: float = 10.0

    def __post_init__(self) -> None:
        if min(self.free_failures, self.client_free_failures) < 0:
            raise ValueError("free failures must be >= 0")
        if min(self.client_in_flight, self.max_hashes) < 1:
            raise ValueError("client_in_flight and max_hashes must be >= 1")
        for name in ("base_s", "max_s", "forget_s", "hash_wait_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")


@dataclass
class _Failures:
    count: int = 0
    last: float = 0.0


class LoginGate:
    """Checks log-ins against the ``users`` table under a :class:`LoginPolicy`.

    Args:
        session_factory: database sessions.
        passwords: the argon2 hasher (an unknown user name costs one check too).
        policy: the limits.
        clock: wall clock [s since the epoch] (shared through the database; injectable for
            tests).
        max_keys: clients remembered (the oldest forgotten first).
    """

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        passwords: Passwords,
        policy: LoginPolicy,
        clock: Callable[[], float] = time.time,
        max_keys: int = 10_000,
    ) -> None:
        self._factory = session_factory
        self.passwords = passwords
        self.policy = policy
        self._clock = clock
        self._max_keys = max_keys
        self._failures: OrderedDict[str, _Failures] = OrderedDict()
        self._in_flight: dict[str, int] = {}
        self._lock = threading.Lock()
        self._hashes = threading.BoundedSemaphore(policy.max_hashes)
        self.checks = 0
        """Password checks (hashes) made so far."""

    # -- bookkeeping -------------------------------------------------------------------

    def failures(self, key: str) -> int:
        """Consecutive failures remembered for ``key`` (``user:<name>`` or ``client:<id>``)."""
        with self._lock:
            f = self._stored(key) if key.startswith("user:") else self._failures.get(key)
            return 0 if f is None else f.count

    def _stored(self, account: str) -> _Failures | None:
        """An account's failures as the database holds them."""
        with self._factory() as db:
            row = db.get(LoginFailure, account.removeprefix("user:"))
            return None if row is None else _Failures(row.count, row.last_at)

    def _lock_left(self, key: str, free: int, now: float) -> float:
        f = self._stored(key) if key.startswith("user:") else self._failures.get(key)
        if f is None:
            return 0.0
        if key.startswith("client:") and now - f.last > self.policy.forget_s:
            del self._failures[key]
            return 0.0
        excess = f.count - free
        if excess < 0:
            return 0.0
        wait = min(self.policy.max_s, self.policy.base_s * 2.0 ** min(excess, 30))
        return max(0.0, min(wait, f.last + wait - now))  # a clock set back: still ≤ wait

    def _record_failure(self, account: str, client: str, now: float) -> None:
        f = self._failures.pop(client, None) or _Failures()
        f.count += 1
        f.last = now
        self._failures[client] = f
        while len(self._failures) > self._max_keys:
            self._failures.popitem(last=False)
        name = account.removeprefix("user:")
        with self._factory() as db:  # one more, atomically, whoever else counts meanwhile
            bump = (update(LoginFailure).where(LoginFailure.account == name)
                    .values(count=LoginFailure.count + 1, last_at=now))  # fmt: skip
            if db.execute(bump).rowcount == 0:  # type: ignore[attr-defined]
                db.add(LoginFailure(account=name, count=1, last_at=now))
                try:
                    db.commit()
                    return
                except IntegrityError:  # another process made the row meanwhile
                    db.rollback()
                    db.execute(bump)
            db.commit()

    def _clear(self, account: str) -> None:
        with self._factory() as db:
            db.execute(delete(LoginFailure).where(
                LoginFailure.account == account.removeprefix("user:")))  # fmt: skip
            db.commit()

    def _admit(self, account: str, client: str) -> LoginRefused | None:
        p = self.policy
        now = self._clock()
        left = max(
            self._lock_left(account, p.free_failures, now),
            self._lock_left(client, p.client_free_failures, now),
        )
        if left > 0:
            return LoginRefused("locked", max(1, math.ceil(left)))
        busy = self._in_flight.get(account, 0) >= 1
        if busy or self._in_flight.get(client, 0) >= p.client_in_flight:
            return LoginRefused("in_progress", 1)
        for key in (account, client):
            self._in_flight[key] = self._in_flight.get(key, 0) + 1
        return None

    def _release(self, account: str, client: str) -> None:
        for key in (account, client):
            n = self._in_flight.get(key, 0) - 1
            if n > 0:
                self._in_flight[key] = n
            else:
                self._in_flight.pop(key, None)

    # -- the check ---------------------------------------------------------------------

    def attempt(
        self, username: str, password: str, client: str, via: str = "api"
    ) -> User | LoginRefused | None:
        """Check one log-in attempt.

        Args:
            username: the user name typed.
            password: the password typed.
            client: who is trying (client address, browser tab id).
            via: where the attempt came from, for the audit log (``api``, ``dashboard``).

        Returns:
            The active account when the password matches; ``None`` when it does not, the
            account is unknown or inactive (one answer for all three); a
            :class:`LoginRefused` when the attempt was not checked at all.
        """
        account = f"user:{username}"[:MAX_KEY_LEN]
        client_key = f"client:{client}"[:MAX_KEY_LEN]
        with self._lock:
            refused = self._admit(account, client_key)
        if refused is not None:
            self._audit(username, "login_refused", {"via": via, "reason": refused.reason})
            return refused
        try:
            if not self._hashes.acquire(timeout=self.policy.hash_wait_s):
                return LoginRefused("busy", 1)
            try:
                user = self._check(username, password)
            finally:
                self._hashes.release()
            with self._lock:
                if user is None:
                    self._record_failure(account, client_key, self._clock())
                else:
                    self._clear(account)
        finally:
            with self._lock:
                self._release(account, client_key)
        if user is None:
            self._audit(username, "login_failed", {"via": via})
        else:
            self._audit(user.username, "login", {"via": via})
        return user

    def _check(self, username: str, password: str) -> User | None:
        with self._lock:
            self.checks += 1
        with self._factory() as db:
            user = db.scalar(select(User).where(User.username == username)) if username else None
            ok = self.passwords.verify(user.password_hash if user else None, password)
            if not ok or user is None or not user.active:
                return None
            db.expunge(user)
            return user

    def _audit(self, actor: str, action: str, detail: dict[str, str]) -> None:
        with self._factory() as db:
            record_audit(db, actor[:64], action, "auth", detail)
