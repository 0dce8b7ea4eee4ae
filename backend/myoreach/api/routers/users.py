"""``/api/v1/users``: accounts, for admins (create, list, change role, deactivate, reset
the password, revoke tokens). Each change is audited; each that changes what the account
may do revokes its tokens at once."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response

from myoreach.api.deps import AdminPrincipal, DbSession
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.routers._common import UserId
from myoreach.api.schemas.accounts import AccountCreate, AccountOut, AccountUpdate, PasswordReset
from myoreach.services.accounts import (
    AccountError,
    UnknownAccountError,
    create_account,
    list_accounts,
    revoke_tokens,
    set_password,
    update_account,
)
from myoreach.services.login import LoginGate

router = APIRouter(prefix="/users", tags=["users"], responses=AUTH_ERRORS)

_CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"model": ErrorBody, "description": "Refused (name taken, last admin)"}
}


def _fail(exc: AccountError) -> HTTPException:
    return HTTPException(404 if isinstance(exc, UnknownAccountError) else 409, str(exc))


@router.get("")
def list_users(db: DbSession, who: AdminPrincipal) -> list[AccountOut]:
    """Every account, oldest first."""
    return [AccountOut.model_validate(u) for u in list_accounts(db)]


@router.post("", status_code=201, responses=_CONFLICT)
def create_user(
    body: AccountCreate, request: Request, db: DbSession, who: AdminPrincipal
) -> AccountOut:
    """Create an account (user name 3-64 of ``A-Z a-z 0-9 _ . -``, password ≥ 10)."""
    gate: LoginGate = request.app.state.login_gate
    try:
        user = create_account(
            db, gate.passwords, body.username, body.role, body.password, who.username
        )
    except AccountError as exc:
        raise _fail(exc) from None
    return AccountOut.model_validate(user)


@router.patch("/{user_id}", responses=_CONFLICT)
def update_user(
    user_id: UserId, body: AccountUpdate, db: DbSession, who: AdminPrincipal
) -> AccountOut:
    """Change the role or the active flag; the account's tokens are revoked. The last
    active admin cannot be demoted or deactivated."""
    try:
        user = update_account(db, user_id, who.username, role=body.role, active=body.active)
    except AccountError as exc:
        raise _fail(exc) from None
    return AccountOut.model_validate(user)


@router.post("/{user_id}/password", status_code=204, responses=_CONFLICT)
def reset_user_password(
    user_id: UserId, body: PasswordReset, request: Request, db: DbSession, who: AdminPrincipal
) -> Response:
    """Set a new password for the account; its tokens are revoked."""
    gate: LoginGate = request.app.state.login_gate
    try:
        set_password(db, gate.passwords, user_id, body.new_password, who.username, own=False)
    except AccountError as exc:
        raise _fail(exc) from None
    return Response(status_code=204)


@router.post("/{user_id}/revoke", status_code=204, responses=_CONFLICT)
def revoke_user_tokens(user_id: UserId, db: DbSession, who: AdminPrincipal) -> Response:
    """Revoke every token of the account now (a lost laptop, a shared password)."""
    try:
        revoke_tokens(db, user_id, who.username, "revoked by an admin")
    except AccountError as exc:
        raise _fail(exc) from None
    return Response(status_code=204)
