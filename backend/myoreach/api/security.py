"""Passwords (argon2), access tokens (JWT HS256 with expiry and scopes), login throttling."""

from __future__ import annotations

import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Final

import jwt
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError

#: OAuth2 scopes of the API and what they grant.
SCOPES: Final[dict[str, str]] = {
    "read": "Read patients, sessions, metrics, progress and models.",
    "write": "Create and update patients, scores, calibrations; run sessions.",
    "export": "Export session data (CSV, JSON, EDF+).",
    "admin": "Read the audit log.",
}

#: Scopes each role may hold.
ROLE_SCOPES: Final[dict[str, tuple[str, ...]]] = {
    "clinician": ("read", "write", "export"),
    "admin": ("read", "write", "export", "admin"),
}

JWT_ALGORITHM: Final[str] = "HS256"
_TOKEN_TYPE: Final[str] = "access"


class InvalidTokenError(ValueError):
    """A token is malformed, forged, expired or of the wrong type."""


class Passwords:
    """Argon2id password hashing with a given cost.

    Args:
        time_cost: Argon2 iterations.
        memory_kib: Argon2 memory [KiB].
        parallelism: Argon2 lanes.

    Verification reads the cost from each stored hash, so the cost can change over time.
    """

    def __init__(self, time_cost: int = 3, memory_kib: int = 65536, parallelism: int = 4) -> None:
        self._hasher = PasswordHasher(
            time_cost=time_cost, memory_cost=memory_kib, parallelism=parallelism
        )
        # Verified against when the username is unknown, so both cases cost the same time.
        self._dummy = self._hasher.hash("myoreach-dummy-password")

    def hash(self, password: str) -> str:
        """Salted argon2id hash of ``password``."""
        return self._hasher.hash(password)

    def verify(self, password_hash: str | None, password: str) -> bool:
        """True if ``password`` matches ``password_hash``. ``None`` (unknown user) still
        spends the time of one verification and returns False."""
        try:
            ok = self._hasher.verify(password_hash or self._dummy, password)
        except (VerifyMismatchError, VerificationError, InvalidHashError):
            return False
        return ok and password_hash is not None


_default: Passwords | None = None


def default_passwords() -> Passwords:
    """The process-wide :class:`Passwords` with argon2-cffi's recommended cost."""
    global _default
    if _default is None:
        _default = Passwords()
    return _default


def hash_password(password: str) -> str:
    """Argon2id hash of ``password`` at the recommended cost."""
    return default_passwords().hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    """Check ``password`` against ``password_hash`` (see :meth:`Passwords.verify`)."""
    return default_passwords().verify(password_hash, password)


@dataclass(frozen=True)
class TokenClaims:
    """Verified claims of an access token: user, scopes, expiry (UNIX time [s])."""

    subject: str
    scopes: tuple[str, ...]
    expires_at: float
    token_id: str


def create_access_token(
    subject: str,
    scopes: tuple[str, ...] | list[str],
    secret: str,
    lifetime_s: float,
    now: float | None = None,
) -> str:
    """A signed JWT for ``subject`` holding ``scopes``, valid for ``lifetime_s`` [s]."""
    issued = time.time() if now is None else now
    payload = {
        "sub": subject,
        "scope": " ".join(scopes),
        "iat": int(issued),
        "exp": int(issued + lifetime_s),
        "jti": uuid.uuid4().hex,
        "typ": _TOKEN_TYPE,
    }
    return jwt.encode(payload, secret, algorithm=JWT_ALGORITHM)


def decode_access_token(token: str, secret: str) -> TokenClaims:
    """Verify signature, expiry and type of ``token``.

    Raises:
        InvalidTokenError: on any failure (the message says which, for logs; never shown to
            the client in detail).
    """
    try:
        payload = jwt.decode(
            token,
            secret,
            algorithms=[JWT_ALGORITHM],
            options={"require": ["exp", "sub", "iat"]},
        )
    except jwt.ExpiredSignatureError as exc:
        raise InvalidTokenError("token expired") from exc
    except jwt.PyJWTError as exc:
        raise InvalidTokenError(f"invalid token: {type(exc).__name__}") from exc
    if payload.get("typ") != _TOKEN_TYPE or not isinstance(payload.get("sub"), str):
        raise InvalidTokenError("invalid token: wrong type")
    scope = payload.get("scope", "")
    if not isinstance(scope, str):
        raise InvalidTokenError("invalid token: bad scope claim")
    return TokenClaims(
        subject=payload["sub"],
        scopes=tuple(s for s in scope.split() if s in SCOPES),
        expires_at=float(payload["exp"]),
        token_id=str(payload.get("jti", "")),
    )


def grant_scopes(role: str, requested: list[str]) -> tuple[str, ...]:
    """Scopes granted to ``role`` for a request: the requested ones it may hold, or all of
    them when none is requested."""
    allowed = ROLE_SCOPES.get(role, ())
    if not requested:
        return allowed
    return tuple(s for s in allowed if s in requested)


class LoginThrottle:
    """Slows down repeated failed logins per key (username, client address).

    After ``free_failures`` failures, each further attempt waits
    ``base_s · 2^(failures − free_failures)`` seconds, capped at ``max_s``. A success resets
    the key. At most ``max_keys`` keys are remembered (oldest forgotten first).
    """

    def __init__(
        self, free_failures: int, base_s: float, max_s: float, max_keys: int = 10_000
    ) -> None:
        self.free_failures = free_failures
        self.base_s = base_s
        self.max_s = max_s
        self.max_keys = max_keys
        self._failures: OrderedDict[str, int] = OrderedDict()
        self._lock = threading.Lock()

    def failures(self, key: str) -> int:
        """Number of consecutive failures recorded for ``key``."""
        with self._lock:
            return self._failures.get(key, 0)

    def delay_for(self, *keys: str) -> float:
        """Delay [s] to apply before answering the next attempt for any of ``keys``."""
        n = max((self.failures(k) for k in keys), default=0)
        excess = n - self.free_failures
        if excess < 0 or self.base_s <= 0:
            return 0.0
        return float(min(self.max_s, self.base_s * 2.0 ** min(excess, 30)))

    def record_failure(self, *keys: str) -> None:
        """Count one failure for each of ``keys``."""
        with self._lock:
            for key in keys:
                self._failures[key] = self._failures.pop(key, 0) + 1
            while len(self._failures) > self.max_keys:
                self._failures.popitem(last=False)

    def reset(self, *keys: str) -> None:
        """Forget the failures of ``keys`` (after a successful login)."""
        with self._lock:
            for key in keys:
                self._failures.pop(key, None)
