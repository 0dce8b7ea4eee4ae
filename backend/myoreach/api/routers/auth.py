"""``POST /api/v1/auth/token``: OAuth2 password flow, short-lived bearer tokens."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import OAuth2PasswordRequestForm
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.api.deps import SettingsDep, get_session_factory
from myoreach.api.errors import ErrorBody
from myoreach.api.schemas.auth import TokenOut
from myoreach.api.security import (
    LoginThrottle,
    Passwords,
    create_access_token,
    grant_scopes,
)
from myoreach.services.audit import record_audit
from myoreach.storage import User

router = APIRouter(tags=["auth"])

_BAD_LOGIN = "incorrect username or password"


def _check(
    factory: sessionmaker[Session], passwords: Passwords, username: str, password: str
) -> User | None:
    with factory() as db:
        user = db.scalar(select(User).where(User.username == username))
        ok = passwords.verify(user.password_hash if user else None, password)
        return user if ok and user is not None and user.active else None


def _audit(factory: sessionmaker[Session], actor: str, action: str) -> None:
    with factory() as db:
        record_audit(db, actor[:64], action, "auth")


@router.post(
    "/auth/token",
    responses={
        401: {"model": ErrorBody, "description": "Wrong credentials"},
        422: {"model": ErrorBody, "description": "Malformed form"},
    },
)
async def login(
    request: Request,
    form: Annotated[OAuth2PasswordRequestForm, Depends()],
    settings: SettingsDep,
) -> TokenOut:
    """Exchange username and password for a bearer token (form fields ``username``,
    ``password``, optional ``scope``). Wrong credentials answer 401 without saying which
    part was wrong; repeated failures for a username or client are answered ever slower."""
    throttle: LoginThrottle = request.app.state.login_throttle
    factory = get_session_factory(request)
    client = request.client.host if request.client else "?"
    keys = (f"user:{form.username}", f"client:{client}")
    delay = throttle.delay_for(*keys)
    if delay > 0:
        await asyncio.sleep(delay)
    user = await run_in_threadpool(
        _check, factory, request.app.state.passwords, form.username, form.password
    )
    if user is None:
        throttle.record_failure(*keys)
        await run_in_threadpool(_audit, factory, form.username, "login_failed")
        raise HTTPException(401, _BAD_LOGIN, headers={"WWW-Authenticate": "Bearer"})
    throttle.reset(*keys)
    scopes = grant_scopes(user.role, form.scopes)
    if not scopes:
        raise HTTPException(401, _BAD_LOGIN, headers={"WWW-Authenticate": "Bearer"})
    await run_in_threadpool(_audit, factory, user.username, "login")
    token = create_access_token(
        user.username, scopes, request.app.state.jwt_secret, settings.token_lifetime_s
    )
    return TokenOut(
        access_token=token, expires_in=int(settings.token_lifetime_s), scope=" ".join(scopes)
    )
