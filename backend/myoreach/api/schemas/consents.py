"""Schemas of patients' consents."""

from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import Field

from myoreach.api.schemas.common import InModel, OutModel, UtcDatetime
from myoreach.services.consents import MAX_NOTE

Scope = Literal["treatment", "data_export", "research"]


def _treatment() -> list[Scope]:
    return ["treatment"]


class ConsentIn(InModel):
    """A consent as given: the day (UTC date, not in the future), what it covers
    (``treatment``: robot sessions, needed before the first one; ``data_export``;
    ``research``) and a note (where the signed form is kept)."""

    given_on: dt.date
    scopes: list[Scope] = Field(default_factory=_treatment, min_length=1, max_length=3)
    note: str = Field(default="", max_length=MAX_NOTE, examples=["signed form in paper file"])


class ConsentWithdrawal(InModel):
    """The day a consent is withdrawn (default today)."""

    on: dt.date | None = None


class ConsentOut(OutModel):
    """A recorded consent (``withdrawn_on``: null while in force)."""

    id: int
    patient_id: int
    given_on: dt.date
    scopes: list[str]
    note: str
    recorded_by: str
    withdrawn_on: dt.date | None
    withdrawn_by: str
    created_at: UtcDatetime
