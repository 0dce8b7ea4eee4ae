"""FastAPI dependencies: database session, settings, authenticated principal with scopes."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, Security
from fastapi.security import OAuth2PasswordBearer, SecurityScopes
from sqlalchemy.orm import Session, sessionmaker

from myoreach.api.security import InvalidTokenError, decode_access_token
from myoreach.api.settings import ApiSettings
from myoreach.api.station import StationClient
from myoreach.services.accounts import SCOPES, authorize

TOKEN_URL = "/api/v1/auth/token"

oauth2_scheme = OAuth2PasswordBearer(tokenUrl=TOKEN_URL, scopes=SCOPES, auto_error=False)


@dataclass(frozen=True)
class Principal:
    """The authenticated caller: the account as the database says now, with the token's
    scopes capped by the account's current role."""

    user_id: int
    username: str
    role: str
    scopes: tuple[str, ...]
    token_id: str


def get_session_factory(request: Request) -> sessionmaker[Session]:
    """The app's session factory (set by the lifespan)."""
    factory: sessionmaker[Session] = request.app.state.session_factory
    return factory


def get_db(request: Request) -> Iterator[Session]:
    """One database session per request, closed afterwards."""
    with get_session_factory(request)() as session:
        yield session


def get_settings(request: Request) -> ApiSettings:
    """The API settings of the running app."""
    settings: ApiSettings = request.app.state.settings
    return settings


def get_station(request: Request) -> StationClient:
    """The station client of the running app."""
    station: StationClient = request.app.state.station
    return station


DbSession = Annotated[Session, Depends(get_db)]
SettingsDep = Annotated[ApiSettings, Depends(get_settings)]
StationDep = Annotated[StationClient, Depends(get_station)]


def _unauthorized(scopes: SecurityScopes) -> HTTPException:
    value = f'Bearer scope="{scopes.scope_str}"' if scopes.scopes else "Bearer"
    return HTTPException(401, "not authenticated", headers={"WWW-Authenticate": value})


def get_principal(
    security_scopes: SecurityScopes,
    request: Request,
    token: Annotated[str | None, Depends(oauth2_scheme)],
    db: DbSession,
) -> Principal:
    """Verify the bearer token, that its account is still active and the token not revoked,
    and the required scopes (capped by the account's role at this moment).

    Raises:
        HTTPException: 401 for a missing/invalid/expired/revoked token or inactive account,
            403 when a required scope is missing.
    """
    if not token:
        raise _unauthorized(security_scopes)
    try:
        claims = decode_access_token(token, request.app.state.jwt_secret)
    except InvalidTokenError:
        raise _unauthorized(security_scopes) from None
    account = authorize(db, claims.user_id, claims.version, claims.scopes)
    if account is None:
        raise _unauthorized(security_scopes)
    missing = [s for s in security_scopes.scopes if s not in account.scopes]
    if missing:
        raise HTTPException(403, f"token lacks scope: {' '.join(missing)}")
    return Principal(
        user_id=account.id,
        username=account.username,
        role=account.role,
        scopes=account.scopes,
        token_id=claims.token_id,
    )


AnyPrincipal = Annotated[Principal, Security(get_principal)]
ReadPrincipal = Annotated[Principal, Security(get_principal, scopes=["read"])]
WritePrincipal = Annotated[Principal, Security(get_principal, scopes=["write"])]
ExportPrincipal = Annotated[Principal, Security(get_principal, scopes=["export"])]
AdminPrincipal = Annotated[Principal, Security(get_principal, scopes=["admin"])]
