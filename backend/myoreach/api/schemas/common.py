"""Shared schema pieces: UTC timestamps, pagination."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Generic, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field


def _as_utc(value: datetime) -> datetime:
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


#: A timestamp, always rendered with its UTC offset (SQLite returns naive UTC values).
UtcDatetime = Annotated[datetime, AfterValidator(_as_utc)]

T = TypeVar("T")


class OutModel(BaseModel):
    """Base of response schemas, read from ORM objects."""

    model_config = ConfigDict(from_attributes=True)


class InModel(BaseModel):
    """Base of request schemas: unknown fields are refused."""

    model_config = ConfigDict(extra="forbid")


class Page(BaseModel, Generic[T]):
    """One page of a list: ``items`` from ``offset``, at most ``limit``, of ``total``."""

    items: list[T]
    total: int = Field(ge=0)
    offset: int = Field(ge=0)
    limit: int = Field(ge=1)
