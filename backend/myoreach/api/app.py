"""The FastAPI application factory of the MyoReach REST API."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.middleware.cors import CORSMiddleware
from starlette.middleware.trustedhost import TrustedHostMiddleware

from myoreach.api.docs_pages import API_POLICY, install_docs
from myoreach.api.errors import install_error_handlers
from myoreach.api.middleware import (
    AccessLogMiddleware,
    BodySizeLimitMiddleware,
    SecurityHeadersMiddleware,
    UnhandledErrorMiddleware,
)
from myoreach.api.routers import (
    audit,
    auth,
    consents,
    health,
    models,
    patients,
    plans,
    sessions,
    users,
)
from myoreach.api.routers import station as station_router
from myoreach.api.settings import ApiSettings
from myoreach.api.station import NoStation, StationClient
from myoreach.services.access_settings import resolve_jwt_secret
from myoreach.services.login import LoginGate
from myoreach.storage import make_engine, make_session_factory, upgrade_database

API_PREFIX = "/api/v1"


def create_app(settings: ApiSettings, station: StationClient | None = None) -> FastAPI:
    """Build the API app. The lifespan makes the data directory owner-only, migrates the
    database to the latest schema, opens the engine and disposes of it at shutdown.

    Args:
        settings: The API process settings.
        station: Link to the training station; default :class:`NoStation` (none connected).
    """

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await run_in_threadpool(settings.ensure_data_dir)  # owner-only, fixed if looser
        await run_in_threadpool(upgrade_database, settings.database_url)
        engine = make_engine(settings.database_url)
        app.state.session_factory = make_session_factory(engine)
        app.state.login_gate = LoginGate(
            app.state.session_factory, app.state.passwords, settings.login_policy()
        )
        try:
            yield
        finally:
            engine.dispose()

    app = FastAPI(
        title="MyoReach API",
        version="1.0.0",
        summary="Patients, sessions, metrics, progress and exports of MyoReach stations.",
        lifespan=lifespan,
        docs_url=None,  # served offline by install_docs
        redoc_url=None,
        openapi_url="/openapi.json",
    )
    app.state.settings = settings
    app.state.station = station if station is not None else NoStation()
    app.state.jwt_secret = resolve_jwt_secret(settings)
    app.state.passwords = settings.passwords()
    install_error_handlers(app)
    install_docs(app, "/openapi.json")

    for module in (
        health, auth, users, patients, consents, plans, sessions, models, audit, station_router,
    ):  # fmt: skip
        app.include_router(module.router, prefix=API_PREFIX)

    app.add_middleware(UnhandledErrorMiddleware)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "PATCH", "PUT", "DELETE"],
            allow_headers=["Authorization", "Content-Type"],
        )
    app.add_middleware(BodySizeLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(AccessLogMiddleware)
    hosts = list(settings.allowed_hosts)
    if settings.api_host not in ("0.0.0.0", "::", *hosts):
        hosts.append(settings.api_host)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=hosts)
    # outermost: every answer carries them
    app.add_middleware(SecurityHeadersMiddleware, default_policy=API_POLICY)
    return app
