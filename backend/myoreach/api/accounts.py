"""Creating accounts: the one place that writes ``users`` rows (CLI and first start).

On a fresh station nobody could log in, so :func:`ensure_first_admin` creates an ``admin``
account with a random password on first start, writes that password to a file readable by
the owner only (mode 0600) and returns it once, to be shown to whoever started the station.
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.api.security import Passwords
from myoreach.api.settings import ApiSettings
from myoreach.services.audit import record_audit
from myoreach.storage import USER_ROLES, User

MIN_PASSWORD_LEN = 10
USERNAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{3,64}$")
FIRST_ADMIN = "admin"
FIRST_ADMIN_PASSWORD_FILE = "initial_admin_password"


class AccountError(ValueError):
    """An account cannot be created as asked (bad name, role or password, or it exists)."""


def passwords_for(settings: ApiSettings) -> Passwords:
    """The password hasher with the cost configured in ``settings``."""
    return Passwords(
        settings.argon2_time_cost, settings.argon2_memory_kib, settings.argon2_parallelism
    )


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
    if len(password) < MIN_PASSWORD_LEN:
        raise AccountError(f"password must have at least {MIN_PASSWORD_LEN} characters")
    if db.scalar(select(User).where(User.username == username)) is not None:
        raise AccountError(f"user {username!r} already exists")
    user = User(username=username, password_hash=passwords.hash(password), role=role)
    db.add(user)
    db.commit()
    record_audit(db, actor, "account_create", f"user:{user.id}", {"role": role})
    return user


def ensure_first_admin(db: Session, settings: ApiSettings) -> str | None:
    """Create the ``admin`` account if the station has no account at all.

    Returns:
        The new password (also written to ``<data_dir>/initial_admin_password``, mode 0600),
        or ``None`` when accounts already exist (nothing is changed then).
    """
    if db.scalar(select(func.count()).select_from(User)) != 0:
        return None
    password = secrets.token_urlsafe(12)
    path = Path(settings.ensure_data_dir()) / FIRST_ADMIN_PASSWORD_FILE
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.fchmod(fd, 0o600)  # a file left by an earlier install keeps no looser mode
    with os.fdopen(fd, "w") as f:
        f.write(password + "\n")
    create_account(db, passwords_for(settings), FIRST_ADMIN, "admin", password, actor="station")
    return password
