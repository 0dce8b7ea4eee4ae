"""ASGI middleware: request body size limit, an access log without patient data, and the
security headers of every response."""

from __future__ import annotations

import logging
import time
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from myoreach.api.errors import error_response

_log = logging.getLogger("myoreach.api.access")


def route_template(scope: Scope, prefix: str = "/api/v1") -> str:
    """The matched route's path template (``/api/v1/patients/{patient_id}``), or
    ``<unmatched>``: never the concrete path, which carries ids. Routers included under
    ``prefix`` report their path relative to it; the prefix is put back."""
    path = getattr(scope.get("route"), "path", None)
    if path is None:
        return "<unmatched>"
    full = str(scope.get("path", ""))
    if full.startswith(prefix + "/") and not str(path).startswith(prefix + "/"):
        return prefix + str(path)
    return str(path)


class BodySizeLimitMiddleware:
    """Answers 413 when a request body exceeds ``max_bytes`` (declared or streamed)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        message = f"request body larger than {self.max_bytes} bytes"
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > self.max_bytes or declared < 0:
                    await error_response(413 if declared >= 0 else 400, message)(
                        scope, receive, send
                    )
                    return
        seen = 0
        started = False
        refused = False

        async def limited_receive() -> Message:
            nonlocal seen, refused
            if refused:
                return {"type": "http.disconnect"}
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max_bytes and not started:
                    # Answer 413 now; the app sees a disconnect and its answer is dropped.
                    refused = True
                    await error_response(413, message)(scope, receive, send)
                    return {"type": "http.disconnect"}
            return msg

        async def tracking_send(msg: Message) -> None:
            nonlocal started
            if refused:
                return
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        await self.app(scope, limited_receive, tracking_send)


class AccessLogMiddleware:
    """Logs method, route template (``/patients/{patient_id}``), status and duration only:
    no ids, query strings or bodies, so no patient data reaches the application log."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status: dict[str, Any] = {"code": 0}

        async def send_wrapper(msg: Message) -> None:
            if msg["type"] == "http.response.start":
                status["code"] = msg["status"]
            await send(msg)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = route_template(scope)
            _log.info(
                "%s %s %s %.1fms",
                scope["method"],
                route,
                status["code"],
                (time.perf_counter() - t0) * 1e3,
            )


#: Headers every API response carries: patient data is never cached (by a browser, a
#: proxy, or the back button of a shared clinic PC), never sniffed into another type,
#: never framed, and no URL (with its ids) leaks to another site in a Referer.
SECURITY_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"cache-control", b"no-store"),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
)


class SecurityHeadersMiddleware:
    """Sets :data:`SECURITY_HEADERS` on every HTTP response (replacing the app's own), and
    ``default_policy`` as its content security policy unless the response brought its own
    (the documentation pages do, with a nonce for their script).

    Args:
        app: the ASGI app.
        default_policy: the ``Content-Security-Policy`` of responses without one.
    """

    def __init__(self, app: ASGIApp, default_policy: str) -> None:
        self.app = app
        self.policy = (b"content-security-policy", default_policy.encode())

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        names = {name for name, _ in SECURITY_HEADERS}

        async def with_headers(msg: Message) -> None:
            if msg["type"] == "http.response.start":
                kept = [(k, v) for k, v in msg.get("headers", []) if k.lower() not in names]
                if not any(k.lower() == self.policy[0] for k, _ in kept):
                    kept.append(self.policy)
                msg["headers"] = kept + list(SECURITY_HEADERS)
            await send(msg)

        await self.app(scope, receive, with_headers)


class UnhandledErrorMiddleware:
    """Turns an unexpected exception into the common 500 body and logs only its type and
    route: exception messages (e.g. SQL parameters) may hold patient data, so neither they
    nor tracebacks reach the log."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:
            route = route_template(scope)
            _log.error("unhandled %s in %s %s", type(exc).__name__, scope["method"], route)
            if not started:
                await error_response(500, "internal server error")(scope, receive, send)
