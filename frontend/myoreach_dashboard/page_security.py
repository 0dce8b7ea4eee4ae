"""HTTP hardening of the dashboard's and the patient screen's pages (served by viser).

viser serves its page and its WebSocket from one ``websockets`` server and lets an
application change neither its headers nor its checks. :func:`harden_viser` gives that
server a ``process_response`` hook (for the servers viser starts from then on in this
process, and only those) that:

- refuses a request whose ``Host`` is not in the allow-list (403; DNS rebinding: a page of
  another site whose name resolves to 127.0.0.1), and a WebSocket whose ``Origin`` is
  another site's (cross-site WebSocket hijacking: a page elsewhere opening a socket to the
  dashboard in the clinician's browser);
- puts on every answer a content security policy, ``nosniff``, ``no-store``, no referrer,
  no framing.

The policy (:func:`content_security_policy`) allows scripts only by their hashes: viser's
one inline bootstrap script (read from the installed viser at start-up, so an upgrade of
viser keeps working or fails the browser tests, never silently opens the page), the module
that script inserts (``'strict-dynamic'``), WebAssembly compilation (its decompressor),
``eval`` (viser runs the JavaScript the server sends, plotly.js among it, by evaluating it:
code that already runs may evaluate strings), and the one inline event handler of
:mod:`myoreach_dashboard.browser_script` (arrow keys, masked password). Any other script,
an inline handler or a ``javascript:`` link included, that markup put on the page (a patient
field rendered as HTML, say) does not run, nor does a script from anywhere else. Styles may
be inline (viser's components set them); images, fonts, connections and workers only from
the page's own origin, ``data:`` and ``blob:``.
"""

from __future__ import annotations

import base64
import hashlib
import http
import re
import threading
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import viser
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from myoreach_dashboard.browser_script import HANDLER

#: The page viser serves (its client build: one HTML file with its scripts inline).
VISER_INDEX: Path = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"

_SCRIPT = re.compile(rb"<script\b[^>]*>(.*?)</script>", re.DOTALL | re.IGNORECASE)


def _sha256(text: bytes) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text).digest()).decode() + "'"


@cache
def content_security_policy(index: Path = VISER_INDEX) -> str:
    """The policy of the dashboard's pages, with the hashes of ``index``'s inline scripts
    and of the browser script's handler.

    Raises:
        RuntimeError: ``index`` is missing or holds no inline script (a viser whose page
            is built differently: the policy would block it).
    """
    try:
        page = index.read_bytes()
    except OSError as exc:
        raise RuntimeError(f"viser's page is not at {index}: {exc}") from exc
    scripts = [m.group(1) for m in _SCRIPT.finditer(page) if m.group(1).strip()]
    if not scripts:
        raise RuntimeError(f"no inline script in viser's page {index}: cannot pin its hash")
    hashes = " ".join(_sha256(s) for s in scripts)
    return "; ".join((
        "default-src 'none'",
        f"script-src {hashes} 'strict-dynamic' 'unsafe-eval' 'wasm-unsafe-eval' 'unsafe-hashes' "
        f"{_sha256(HANDLER.encode())}",
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data: blob:",
        "font-src 'self' data:",
        "connect-src 'self' data: blob:",
        "worker-src 'self' blob:",
        "manifest-src 'self'",
        "base-uri 'none'",
        "form-action 'none'",
        "frame-ancestors 'none'",
    ))  # fmt: skip


#: Headers on every answer of the dashboard's servers (with the policy).
STATIC_HEADERS: tuple[tuple[str, str], ...] = (
    ("X-Content-Type-Options", "nosniff"),
    ("Cache-Control", "no-store"),
    ("Referrer-Policy", "no-referrer"),
    ("X-Frame-Options", "DENY"),
    ("Cross-Origin-Opener-Policy", "same-origin"),
)


def _host_name(value: str) -> str:
    """``Host`` header value → the name without its port (IPv6 brackets kept off)."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:].split("]", 1)[0]
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def allowed_host_names(allowed: Iterable[str], bind_host: str) -> frozenset[str]:
    """The names a request's ``Host`` (and a WebSocket's ``Origin``) may carry: ``allowed``
    plus the bound address when it is a specific one; ``"*"`` in ``allowed`` = any."""
    names = {a.strip().lower() for a in allowed}
    if bind_host not in ("0.0.0.0", "::", ""):
        names.add(bind_host.strip("[]").lower())
    return frozenset(names)


def check_request(request: Request, names: frozenset[str]) -> str | None:
    """Why ``request`` is refused (``None``: it is not)."""
    if "*" in names:
        return None
    host = request.headers.get("Host", "")
    if _host_name(host) not in names:
        return f"host {host!r} is not served here"
    origin = request.headers.get("Origin")
    if request.headers.get("Upgrade", "").lower() == "websocket" and origin is not None:
        parts = urlsplit(origin)
        if parts.hostname is None or parts.hostname.lower() not in names:
            return f"a WebSocket from {origin!r} is not accepted"
    return None


def process_response_hook(
    names: frozenset[str], policy: str
) -> Callable[[Any, Request, Response], Response | None]:
    """A ``websockets`` ``process_response``: refuse by :func:`check_request`, else add the
    headers to the answer."""

    def hook(_connection: Any, request: Request, response: Response) -> Response | None:
        why = check_request(request, names)
        if why is not None:
            body = f"Forbidden: {why}.\n".encode()
            headers = Headers([("Content-Type", "text/plain; charset=utf-8"),
                               ("Content-Length", str(len(body)))])  # fmt: skip
            response = Response(http.HTTPStatus.FORBIDDEN, "Forbidden", headers, body)
        response.headers["Content-Security-Policy"] = policy
        for name, value in STATIC_HEADERS:
            response.headers[name] = value
        return response

    return hook


_lock = threading.Lock()
_names: frozenset[str] | None = None


def harden_viser(allowed_hosts: Iterable[str], bind_host: str) -> None:
    """Give every viser server started from now on in this process the checks and headers
    above (idempotent; the last allow-list given applies).

    Raises:
        RuntimeError: the installed viser is not the one this hook knows how to wrap, or its
            page cannot be pinned (:func:`content_security_policy`).
    """
    global _names
    policy = content_security_policy()
    from viser.infra import _infra  # the module that starts viser's websockets server

    with _lock:
        _names = allowed_host_names(allowed_hosts, bind_host)
        if isinstance(_infra.websockets, _WebsocketsWithHook):
            return
        if not hasattr(_infra.websockets, "asyncio"):
            raise RuntimeError("this viser does not start its server as this hook expects")
        _infra.websockets = _WebsocketsWithHook(_infra.websockets, policy)  # type: ignore[assignment]


class _WebsocketsWithHook:
    """The ``websockets`` package as viser's server module sees it: the same, except that
    ``asyncio.server.serve`` installs :func:`process_response_hook`."""

    def __init__(self, real: Any, policy: str) -> None:
        self._real = real
        self._policy = policy
        self.asyncio = _Namespace(real.asyncio, server=_Namespace(real.asyncio.server,
                                                                  serve=self._serve))  # fmt: skip

    def _serve(self, *args: Any, **kwargs: Any) -> Any:
        names = _names if _names is not None else frozenset({"127.0.0.1", "localhost"})
        if kwargs.get("process_response") is not None:
            raise RuntimeError("viser now sets its own process_response: review this hook")
        kwargs["process_response"] = process_response_hook(names, self._policy)
        return self._real.asyncio.server.serve(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


class _Namespace:
    """A module with some attributes replaced."""

    def __init__(self, real: Any, **overrides: Any) -> None:
        self._real = real
        self.__dict__.update(overrides)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)
