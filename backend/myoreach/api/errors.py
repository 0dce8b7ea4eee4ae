"""One error body for every failure: ``{"error": {"status", "code", "message", "detail"}}``."""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from myoreach.services.errors import ErrorKind, RuleError

_log = logging.getLogger("myoreach.api")


class ErrorInfo(BaseModel):
    """What went wrong: HTTP status, a stable machine code, a human message, and for
    validation errors the location and reason of each problem (never the input value)."""

    status: int
    code: str
    message: str
    detail: list[dict[str, Any]] | None = None


class ErrorBody(BaseModel):
    """Body of every error response."""

    error: ErrorInfo


def _code(status: int) -> str:
    try:
        return HTTPStatus(status).phrase.lower().replace(" ", "_").replace("-", "_")
    except ValueError:
        return "error"


def error_response(
    status: int,
    message: str,
    detail: list[dict[str, Any]] | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    """A JSON response with the common error body."""
    body = ErrorBody(
        error=ErrorInfo(status=status, code=_code(status), message=message, detail=detail)
    )
    return JSONResponse(body.model_dump(), status_code=status, headers=headers)


def _http_exception(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    message = exc.detail if isinstance(exc.detail, str) else _code(exc.status_code)
    return error_response(exc.status_code, message, headers=getattr(exc, "headers", None))


def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    detail = [
        {
            "loc": [str(p) for p in err.get("loc", ())],
            "msg": str(err.get("msg", "")),
            "type": str(err.get("type", "")),
        }
        for err in exc.errors()
    ]
    return error_response(422, "request validation failed", detail=detail)


#: The HTTP status of each kind of broken service rule.
RULE_STATUS: dict[ErrorKind, int] = {"invalid": 422, "not_found": 404, "conflict": 409}


def _rule_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RuleError)
    return error_response(RULE_STATUS[exc.kind], str(exc))


def _unhandled(request: Request, exc: Exception) -> JSONResponse:
    # Log the type and route only: the message may carry request data (patient fields).
    route = getattr(request.scope.get("route"), "path", "?")
    _log.error("unhandled %s in %s %s", type(exc).__name__, request.method, route)
    return error_response(500, "internal server error")


def install_error_handlers(app: FastAPI) -> None:
    """Route HTTP, validation, broken service rules (:class:`~myoreach.services.errors.
    RuleError`: nothing was written) and unexpected errors through :func:`error_response`."""
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(RuleError, _rule_error)
    app.add_exception_handler(Exception, _unhandled)


def _doc(description: str) -> dict[str, Any]:
    return {"model": ErrorBody, "description": description}


#: OpenAPI documentation of the errors an authenticated endpoint may answer.
AUTH_ERRORS: dict[int | str, dict[str, Any]] = {
    400: _doc("Malformed request body"),
    401: _doc("Missing, expired or invalid token"),
    403: _doc("Token lacks the required scope"),
    404: _doc("Not found (or not visible to the caller)"),
    413: _doc("Request body too large"),
    422: _doc("Request validation failed"),
}
