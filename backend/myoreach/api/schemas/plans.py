"""Schemas of treatment plans, the day's prescription and adherence."""

from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import Field

from myoreach.api.schemas.assistance import AssistanceIn, AssistanceOut
from myoreach.api.schemas.common import InModel, OutModel, UtcDatetime
from myoreach.services.plans import (
    MAX_GOAL,
    MAX_PASSES_PER_SESSION,
    MAX_SESSIONS_PER_WEEK,
    Adherence,
    Prescription,
)
from myoreach.tasks import PATH_NAMES

Mode = Literal["open-loop", "closed-loop"]
PathName = Literal[PATH_NAMES]  # type: ignore[valid-type]


class PlanIn(InModel):
    """Prescribe a plan: the dose (sessions a week, passes a session), the mode, the task
    paths taken in turn, the first and last day (both included, UTC dates), a goal, and the
    assistance its sessions get (path guidance and speed, fixed or adaptive; default: the
    paper's)."""

    mode: Mode
    paths: list[PathName] = Field(min_length=1, max_length=len(PATH_NAMES),
                                  examples=[["circle", "sine1"]])  # fmt: skip
    sessions_per_week: int = Field(ge=1, le=MAX_SESSIONS_PER_WEEK, examples=[3])
    passes_per_session: int = Field(ge=1, le=MAX_PASSES_PER_SESSION, examples=[3])
    start_date: dt.date
    end_date: dt.date
    goal: str = Field(default="", max_length=MAX_GOAL)
    assistance: AssistanceIn | None = None


class PlanUpdate(InModel):
    """Partial update of a plan (e.g. an earlier ``end_date`` ends it early)."""

    mode: Mode | None = None
    paths: list[PathName] | None = Field(default=None, min_length=1, max_length=len(PATH_NAMES))
    sessions_per_week: int | None = Field(default=None, ge=1, le=MAX_SESSIONS_PER_WEEK)
    passes_per_session: int | None = Field(default=None, ge=1, le=MAX_PASSES_PER_SESSION)
    start_date: dt.date | None = None
    end_date: dt.date | None = None
    goal: str | None = Field(default=None, max_length=MAX_GOAL)
    assistance: AssistanceIn | None = Field(default=None, description="null: the paper's")


class PlanOut(OutModel):
    """A stored plan."""

    id: int
    patient_id: int
    mode: str
    paths: list[str]
    sessions_per_week: int
    passes_per_session: int
    start_date: dt.date
    end_date: dt.date
    goal: str
    assistance: AssistanceOut | None
    prescribed_by: str
    created_at: UtcDatetime


class PlanWeekOut(OutModel):
    """One plan week: days (both included), sessions and passes prescribed and done, and
    whether it has ``ended``, is ``current`` or ``coming``."""

    index: int
    start: dt.date
    end: dt.date
    sessions_planned: int
    sessions_done: int
    passes_planned: int
    passes_done: int
    state: Literal["ended", "current", "coming"]


class AdherenceOut(OutModel):
    """Prescribed against done on ``today``: ``ratio`` is the sessions that took place (at
    most the dose a week) over the sessions prescribed, in the plan's ended weeks (``null``
    before the first week ends)."""

    plan_id: int
    today: dt.date
    ratio: float | None
    sessions_planned_to_date: int
    sessions_done_to_date: int
    passes_planned_to_date: int
    passes_done_to_date: int
    weeks: list[PlanWeekOut]

    @classmethod
    def of(cls, a: Adherence) -> AdherenceOut:
        """The service's adherence as the API shows it."""
        return cls.model_validate(a)


class PrescriptionOut(OutModel):
    """The session the plan covering ``day`` prescribes: mode, the next path in turn,
    passes, and the week's progress."""

    plan_id: int
    day: dt.date
    mode: str
    path: str
    passes: int
    week_index: int
    sessions_done_this_week: int
    sessions_planned_this_week: int
    sessions_done_today: int
    week_dose_met: bool
    assistance: AssistanceOut | None

    @classmethod
    def of(cls, rx: Prescription) -> PrescriptionOut:
        """The service's prescription as the API shows it."""
        return cls.model_validate(rx)
