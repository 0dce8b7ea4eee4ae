"""The API's documentation pages (Swagger UI at ``/docs``, ReDoc at ``/redoc``), served
offline with a content security policy.

FastAPI's own pages load Swagger UI from a CDN, so on a station PC without internet they are
blank. Here the JavaScript and CSS come from the installed ``fastapi-offline`` package
(mounted at :data:`STATIC_URL`), following FastAPI's "self-hosting JavaScript and CSS for
docs" recipe. Each page gets a fresh nonce for its one inline script and a policy that allows
only this server's scripts, styles, images and connections (:func:`docs_policy`); every other
API response carries :data:`API_POLICY`, which allows nothing at all.
"""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Final

import fastapi_offline
from fastapi import FastAPI, Request
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.staticfiles import StaticFiles
from starlette.responses import HTMLResponse

STATIC_URL: Final[str] = "/docs-static"
ASSETS: Final[Path] = Path(fastapi_offline.__file__).parent / "static"

#: The policy of every API response that is not a documentation page: a JSON answer or a
#: PNG is never a document that may run, load or frame anything.
API_POLICY: Final[str] = "default-src 'none'; frame-ancestors 'none'; base-uri 'none'"


def docs_policy(nonce: str) -> str:
    """The content security policy of a documentation page whose inline script carries
    ``nonce``: scripts, styles, images and fetches from this server only (ReDoc also runs a
    worker from a ``blob:``, and both set inline styles)."""
    return (
        "default-src 'none'; "
        f"script-src 'self' 'nonce-{nonce}'; "
        "style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data:; "
        "font-src 'self'; "
        "connect-src 'self'; "
        "worker-src blob:; "
        "frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
    )


def _with_nonce(page: HTMLResponse) -> HTMLResponse:
    nonce = secrets.token_urlsafe(16)
    html = bytes(page.body).decode().replace("<script>", f'<script nonce="{nonce}">')
    html = html.replace("<script src=", f'<script nonce="{nonce}" src=')
    return HTMLResponse(html, headers={"content-security-policy": docs_policy(nonce)})


def install_docs(app: FastAPI, openapi_url: str) -> None:
    """Serve Swagger UI at ``/docs`` and ReDoc at ``/redoc`` from the installed assets.

    ``app`` must be created with ``docs_url=None`` and ``redoc_url=None``.
    """
    app.mount(STATIC_URL, StaticFiles(directory=ASSETS), name="docs-static")
    redirect = "/docs/oauth2-redirect"
    favicon = f"{STATIC_URL}/favicon.png"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return _with_nonce(
            get_swagger_ui_html(
                openapi_url=f"{root}{openapi_url}",
                title=f"{app.title} - Swagger UI",
                oauth2_redirect_url=f"{root}{redirect}",
                swagger_js_url=f"{root}{STATIC_URL}/swagger-ui-bundle.js",
                swagger_css_url=f"{root}{STATIC_URL}/swagger-ui.css",
                swagger_favicon_url=f"{root}{favicon}",
            )
        )

    @app.get(redirect, include_in_schema=False)
    async def swagger_ui_redirect() -> HTMLResponse:
        return _with_nonce(get_swagger_ui_oauth2_redirect_html())

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return _with_nonce(
            get_redoc_html(
                openapi_url=f"{root}{openapi_url}",
                title=f"{app.title} - ReDoc",
                redoc_js_url=f"{root}{STATIC_URL}/redoc.standalone.js",
                redoc_favicon_url=f"{root}{favicon}",
                with_google_fonts=False,
            )
        )
