"""Settings of the REST API process (``myoreach api``)."""

from __future__ import annotations

from pydantic import Field

from myoreach.services.access_settings import AccessSettings


class ApiSettings(AccessSettings):
    """Settings of the API process (env ``MYOREACH_API_HOST``, ``MYOREACH_JWT_SECRET``, ...):
    the access settings (:class:`~myoreach.services.access_settings.AccessSettings`: log-in,
    tokens, allowed Host names) and the API's own.

    Attributes:
        api_host: Interface to bind; loopback unless configured otherwise.
        api_port: TCP port.
        cors_origins: Origins allowed by CORS (default none: CORS closed).
        max_body_bytes: Largest accepted request body [bytes].
        export_page_rows: Rows fetched per database page while streaming an export.
    """

    api_host: str = "127.0.0.1"
    api_port: int = Field(default=8000, ge=1, le=65535)
    cors_origins: list[str] = Field(default_factory=list)
    max_body_bytes: int = Field(default=1_048_576, gt=0)
    export_page_rows: int = Field(default=5000, ge=1)
