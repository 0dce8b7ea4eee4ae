"""Schemas of accounts: listing, creating and changing them, passwords."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, StringConstraints

from myoreach.api.schemas.common import InModel, OutModel, UtcDatetime
from myoreach.services.accounts import MAX_PASSWORD_LEN, MIN_PASSWORD_LEN

Role = Literal["clinician", "admin"]
Username = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_.-]{3,64}$")]
NewPassword = Annotated[str, Field(min_length=MIN_PASSWORD_LEN, max_length=MAX_PASSWORD_LEN)]
GivenPassword = Annotated[str, Field(min_length=1, max_length=MAX_PASSWORD_LEN)]


class AccountOut(OutModel):
    """An account: id, log-in name, role, whether it may log in, when it was created."""

    id: int
    username: str
    role: Role
    active: bool
    created_at: UtcDatetime


class AccountCreate(InModel):
    """A new account with its first password (at least 10 characters)."""

    username: Username
    role: Role = "clinician"
    password: NewPassword


class AccountUpdate(InModel):
    """Change an account's role or deactivate/reactivate it (omitted fields stay)."""

    role: Role | None = None
    active: bool | None = None


class PasswordReset(InModel):
    """A new password an admin sets for an account."""

    new_password: NewPassword


class PasswordChange(InModel):
    """Changing one's own password: the current one, then the new one."""

    current_password: GivenPassword
    new_password: NewPassword
