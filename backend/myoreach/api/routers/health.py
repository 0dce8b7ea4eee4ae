"""``GET /api/v1/health``: liveness, the only endpoint without a token."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

router = APIRouter(tags=["health"])


class HealthOut(BaseModel):
    """Liveness answer."""

    status: str


@router.get("/health")
def health() -> HealthOut:
    """The API is up."""
    return HealthOut(status="ok")
