"""Accounts: roles and what they may do, creating and changing accounts, revoking tokens.

The one place that writes ``users`` rows, called by the REST API, the dashboard and the CLI.
Every change is written to the audit log, and every change that alters what an account may
do (its password, role or active flag, or a log-out) raises its ``token_version``, which
revokes every token issued to it at once. :func:`authorize` is the check each request makes:
the account's *current* role and active flag, not what its token said when it was issued.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.services.audit import record_audit
from myoreach.services.passwords import Passwords
from myoreach.storage import USER_ROLES, User

#: OAuth2 scopes of the API and what they grant.
SCOPES: Final[dict[str, str]] = {
    "read": "Read patients, sessions, metrics, progress and models.",
    "write": "Create and update patients, scores, calibrations; run sessions.",
    "export": "Export session data (CSV, JSON, EDF+) and print reports (PDF).",
    "admin": "Read the audit log; create, change and deactivate accounts.",
}

#: Scopes each role may hold.
ROLE_SCOPES: Final[dict[str, tuple[str, ...]]] = {
    "clinician": ("read", "write", "export"),
    "admin": ("read", "write", "export", "admin"),
}

MIN_PASSWORD_LEN: Final[int] = 10
MAX_PASSWORD_LEN: Final[int] = 1024
USERNAME_PATTERN: Final[re.Pattern[str]] = re.compile(r"^[A-Za-z0-9_.-]{3,64}$")


class AccountError(ValueError):
    """An account cannot be created or changed as asked (the message says why)."""


class UnknownAccountError(AccountError):
    """No account has the given id."""


@dataclass(frozen=True)
class Account:
    """What a request may do on behalf of an account, as the database says now.

    Attributes:
        id: the account's stable id (tokens name it, not the user name).
        username: its log-in name.
        role: ``clinician`` or ``admin``.
        scopes: the scopes granted: those asked for, capped by the role's.
        token_version: the account's current token version.
    """

    id: int
    username: str
    role: str
    scopes: tuple[str, ...]
    token_version: int


def grant_scopes(role: str, requested: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Scopes granted to ``role`` for a request: the requested ones it may hold, or all of
    them when none is requested."""
    allowed = ROLE_SCOPES.get(role, ())
    if not requested:
        return allowed
    return tuple(s for s in allowed if s in requested)


def authorize(
    db: Session, user_id: int, token_version: int, scopes: tuple[str, ...]
) -> Account | None:
    """The account ``user_id`` if it is active and ``token_version`` is still its current one,
    with ``scopes`` capped by its current role; else ``None`` (revoked, deactivated, gone)."""
    user = db.get(User, user_id)
    if user is None or not user.active or user.token_version != token_version:
        return None
    return _account(user, grant_scopes(user.role, scopes) if scopes else ())


def _account(user: User, scopes: tuple[str, ...]) -> Account:
    return Account(user.id, user.username, user.role, scopes, user.token_version)


def account_of(user: User, requested: list[str] | tuple[str, ...] = ()) -> Account:
    """The :class:`Account` of a freshly authenticated ``user`` with ``requested`` scopes
    (all of its role's when none is requested)."""
    return _account(user, grant_scopes(user.role, requested))


def _check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD_LEN:
        raise AccountError(f"password must have at least {MIN_PASSWORD_LEN} characters")
    if len(password) > MAX_PASSWORD_LEN:
        raise AccountError(f"password must have at most {MAX_PASSWORD_LEN} characters")


def _get(db: Session, user_id: int) -> User:
    user = db.get(User, user_id)
    if user is None:
        raise UnknownAccountError(f"no account with id {user_id}")
    return user


def create_account(
    db: Session, passwords: Passwords, username: str, role: str, password: str, actor: str
) -> User:
    """Validate and add one account, and write ``account_create`` to the audit log.

    Raises:
        AccountError: invalid username, role or password, or the username is taken.
    """
    if role not in USER_ROLES:
        raise AccountError(f"role must be one of {', '.join(USER_ROLES)}, got {role!r}")
    if not USERNAME_PATTERN.match(username):
        raise AccountError("username must be 3-64 characters of letters, digits, '_', '.', '-'")
    _check_password(password)
    if db.scalar(select(User).where(User.username == username)) is not None:
        raise AccountError(f"user {username!r} already exists")
    user = User(username=username, password_hash=passwords.hash(password), role=role)
    db.add(user)
    db.commit()
    record_audit(db, actor, "account_create", f"user:{user.id}", {"role": role})
    return user


def list_accounts(db: Session) -> list[User]:
    """Every account, in the order they were created."""
    return list(db.scalars(select(User).order_by(User.id)))


def _active_admins(db: Session) -> int:
    return int(
        db.scalar(select(func.count()).select_from(User).where(User.role == "admin", User.active))
        or 0
    )


def update_account(
    db: Session, user_id: int, actor: str, role: str | None = None, active: bool | None = None
) -> User:
    """Change an account's role and/or active flag; revokes its tokens when either changes.

    Raises:
        UnknownAccountError: no such account.
        AccountError: an unknown role, or the change would leave no active admin (nobody
            could manage accounts any more).
    """
    user = _get(db, user_id)
    if role is not None and role not in USER_ROLES:
        raise AccountError(f"role must be one of {', '.join(USER_ROLES)}, got {role!r}")
    new_role = user.role if role is None else role
    new_active = user.active if active is None else active
    if (new_role, new_active) == (user.role, user.active):
        return user
    stays_admin = new_role == "admin" and new_active
    if user.role == "admin" and user.active and not stays_admin and _active_admins(db) <= 1:
        raise AccountError("this is the last active admin: make another admin first")
    detail: dict[str, object] = {}
    if new_role != user.role:
        detail["role"] = [user.role, new_role]
    if new_active != user.active:
        detail["active"] = [user.active, new_active]
    user.role, user.active = new_role, new_active
    user.token_version += 1
    db.commit()
    record_audit(db, actor, "account_update", f"user:{user.id}", detail)
    return user


def set_password(
    db: Session, passwords: Passwords, user_id: int, new_password: str, actor: str, own: bool
) -> User:
    """Give the account a new password and revoke its tokens.

    ``own``: account holders change their own password (the caller has checked their current
    one, through :class:`~myoreach.services.login.LoginGate` so that guesses are throttled);
    else an admin resets it. The audit log says which.

    Raises:
        UnknownAccountError: no such account.
        AccountError: the new password is too short or too long.
    """
    user = _get(db, user_id)
    _check_password(new_password)
    user.password_hash = passwords.hash(new_password)
    user.token_version += 1
    db.commit()
    record_audit(db, actor, "password_change" if own else "password_reset", f"user:{user.id}")
    return user


def revoke_tokens(db: Session, user_id: int, actor: str, reason: str = "logout") -> None:
    """Revoke every token issued to the account (a log-out, or an admin's revocation).

    Raises:
        UnknownAccountError: no such account.
    """
    user = _get(db, user_id)
    user.token_version += 1
    db.commit()
    record_audit(db, actor, "tokens_revoked", f"user:{user.id}", {"reason": reason[:64]})
