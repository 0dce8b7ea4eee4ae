"""Schemas of the token endpoint."""

from __future__ import annotations

from pydantic import BaseModel


class TokenOut(BaseModel):
    """OAuth2 access token response. ``expires_in`` [s]; ``scope`` space-separated."""

    access_token: str
    token_type: str = "bearer"
    expires_in: int
    scope: str
