"""``/api/v1/auth``: OAuth2 password flow (short-lived bearer tokens), log-out, own password."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.security import OAuth2PasswordRequestForm

from myoreach.api.deps import AnyPrincipal, DbSession, SettingsDep
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.schemas.accounts import PasswordChange
from myoreach.api.schemas.auth import TokenOut
from myoreach.api.security import create_access_token
from myoreach.services.accounts import AccountError, account_of, revoke_tokens, set_password
from myoreach.services.login import LoginGate, LoginRefused

router = APIRouter(tags=["auth"])

_BAD_LOGIN = "incorrect username or password"
_REFUSED = {
    "locked": "too many failed log-ins: try again in {s} s",
    "in_progress": "another log-in for this account or from this client is being checked: "
    "try again in {s} s",
    "busy": "the server is checking many log-ins: try again in {s} s",
}


@router.post(
    "/auth/token",
    responses={
        401: {"model": ErrorBody, "description": "Wrong credentials"},
        422: {"model": ErrorBody, "description": "Malformed form"},
        429: {"model": ErrorBody, "description": "Too many attempts (see Retry-After)"},
    },
)
async def login(
    request: Request,
    form: Annotated[OAuth2PasswordRequestForm, Depends()],
    settings: SettingsDep,
) -> TokenOut:
    """Exchange username and password for a bearer token (form fields ``username``,
    ``password``, optional ``scope``). Wrong credentials answer 401 without saying which
    part was wrong; after repeated failures, or while another attempt for the same account
    is being checked, the answer is 429 with ``Retry-After`` and no password is checked."""
    gate: LoginGate = request.app.state.login_gate
    outcome = await run_in_threadpool(
        gate.attempt, form.username, form.password, _client(request), "api"
    )
    if isinstance(outcome, LoginRefused):
        raise _refused(outcome)
    account = None if outcome is None else account_of(outcome, form.scopes)
    if account is None or not account.scopes:
        raise HTTPException(401, _BAD_LOGIN, headers={"WWW-Authenticate": "Bearer"})
    token = create_access_token(
        account.id,
        account.scopes,
        request.app.state.jwt_secret,
        settings.token_lifetime_s,
        version=account.token_version,
    )
    return TokenOut(
        access_token=token,
        expires_in=int(settings.token_lifetime_s),
        scope=" ".join(account.scopes),
    )


@router.post("/auth/logout", status_code=204, responses=AUTH_ERRORS)
def logout(db: DbSession, who: AnyPrincipal) -> Response:
    """Log out: every token of the caller's account stops working at once (also those of
    other programs and the dashboard's tabs logged in as the same account)."""
    revoke_tokens(db, who.user_id, who.username, "logout")
    return Response(status_code=204)


@router.post(
    "/auth/password",
    status_code=204,
    responses={
        **AUTH_ERRORS,
        429: {"model": ErrorBody, "description": "Too many attempts (see Retry-After)"},
    },
)
async def change_own_password(
    body: PasswordChange, request: Request, db: DbSession, who: AnyPrincipal
) -> Response:
    """Change the caller's password. The current one is checked like a log-in (a wrong one
    counts as a failed log-in); then every token of the account stops working, so log in
    again with the new password."""
    gate: LoginGate = request.app.state.login_gate
    outcome = await run_in_threadpool(
        gate.attempt, who.username, body.current_password, _client(request), "api"
    )
    if isinstance(outcome, LoginRefused):
        raise _refused(outcome)
    if outcome is None or outcome.id != who.user_id:
        raise HTTPException(422, "the current password is wrong")
    try:
        await run_in_threadpool(
            set_password, db, gate.passwords, who.user_id, body.new_password, who.username, True
        )
    except AccountError as exc:
        raise HTTPException(422, str(exc)) from None
    return Response(status_code=204)


def _client(request: Request) -> str:
    """The client address a log-in attempt is counted against."""
    return request.client.host if request.client else "?"


def _refused(outcome: LoginRefused) -> HTTPException:
    return HTTPException(
        429,
        _REFUSED[outcome.reason].format(s=outcome.retry_after_s),
        headers={"Retry-After": str(outcome.retry_after_s)},
    )
