"""The station's first account.

Accounts are created and changed in :mod:`myoreach.services.accounts`.

On a fresh station nobody could log in, so :func:`ensure_first_admin` creates an ``admin``
account with a random password on first start, writes that password to a file readable by
the owner only (mode 0600) and returns it once, to be shown to whoever started the station.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.services.access_settings import AccessSettings
from myoreach.services.accounts import create_account
from myoreach.storage import User

FIRST_ADMIN = "admin"
FIRST_ADMIN_PASSWORD_FILE = "initial_admin_password"


def ensure_first_admin(db: Session, settings: AccessSettings) -> str | None:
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
    create_account(db, settings.passwords(), FIRST_ADMIN, "admin", password, actor="station")
    return password
