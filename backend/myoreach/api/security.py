"""Access tokens: JWT HS256 naming an account by id, with scopes, expiry and token version.

Passwords are hashed in :mod:`myoreach.services.passwords`, log-ins throttled in
:mod:`myoreach.services.login`, and what a token may still do is decided per request by
:func:`myoreach.services.accounts.authorize` (the account's current role and active flag,
and whether its token version is still the current one).
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from typing import Final

import jwt

from myoreach.services.accounts import SCOPES

JWT_ALGORITHM: Final[str] = "HS256"
_TOKEN_TYPE: Final[str] = "access"


class InvalidTokenError(ValueError):
    """A token is malformed, forged, expired or of the wrong type."""


@dataclass(frozen=True)
class TokenClaims:
    """Verified claims of an access token.

    Attributes:
        user_id: the account's id (the ``sub`` claim).
        scopes: the scopes it was issued with.
        expires_at: expiry (UNIX time [s]).
        token_id: its unique id (``jti``).
        version: the account's token version when it was issued (``ver``).
    """

    user_id: int
    scopes: tuple[str, ...]
    expires_at: float
    token_id: str
    version: int


def create_access_token(
    user_id: int,
    scopes: tuple[str, ...] | list[str],
    secret: str,
    lifetime_s: float,
    version: int,
    now: float | None = None,
) -> str:
    """A signed JWT for account ``user_id`` at token version ``version`` holding ``scopes``,
    valid for ``lifetime_s`` [s]."""
    issued = time.time() if now is None else now
    payload = {
        "sub": str(user_id),
        "ver": version,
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
            options={"require": ["exp", "sub", "iat", "ver"]},
        )
    except jwt.ExpiredSignatureError as exc:
        raise InvalidTokenError("token expired") from exc
    except jwt.PyJWTError as exc:
        raise InvalidTokenError(f"invalid token: {type(exc).__name__}") from exc
    sub, ver = payload.get("sub"), payload.get("ver")
    if payload.get("typ") != _TOKEN_TYPE or not isinstance(sub, str):
        raise InvalidTokenError("invalid token: wrong type")
    if not sub.isdigit() or len(sub) > 18 or type(ver) is not int or ver < 0:
        raise InvalidTokenError("invalid token: no account id or version")
    scope = payload.get("scope", "")
    if not isinstance(scope, str):
        raise InvalidTokenError("invalid token: bad scope claim")
    return TokenClaims(
        user_id=int(sub),
        scopes=tuple(s for s in scope.split() if s in SCOPES),
        expires_at=float(payload["exp"]),
        token_id=str(payload.get("jti", "")),
        version=ver,
    )
