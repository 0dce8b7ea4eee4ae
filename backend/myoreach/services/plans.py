"""Treatment plans and adherence: the one set of rules the API, the dashboard, the reports
and the session service follow.

A plan prescribes a patient ``sessions_per_week`` sessions of ``passes_per_session`` passes
in one mode, over one or more task paths taken in turn, from a start to an end date (both
included, UTC dates). A patient's plans never overlap, so at most one plan covers a day: the
day's prescription (:func:`prescription`) is that plan's next path. To change a running plan,
edit it (:func:`update_plan`) or end it early (an earlier ``end_date``) and prescribe the next.

**Adherence** (:func:`adherence`) counts by plan week: week *k* runs from ``start_date + 7k``
for 7 days (the last week ends with the plan, and its dose is the weekly dose times its
share of 7 days, rounded, at least 1). A session *took place* when it was given under the
plan and ended with at least one completed pass; its completed passes are the passes done.
The adherence to date is the sessions that took place in the plan's ended weeks, at most the
week's dose each (an extra session does not make up for a missed week), over the dose of
those weeks; the current week is reported on its own ("1 of 3 so far").

Every function takes an open SQLAlchemy session, validates its whole input first (bad input
raises :class:`PlanRuleError` and writes nothing), commits its own change and writes one
audit entry (ids only).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from datetime import UTC, date, datetime, timedelta
from typing import Any, Final

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.services.audit import record_audit
from myoreach.services.errors import RuleError
from myoreach.services.patients import refuse_archived
from myoreach.storage import SESSION_MODES, Patient, TrainingSession, TreatmentPlan, Trial
from myoreach.tasks import PATH_NAMES
from myoreach.tasks.assistance import assistance_from

#: Most sessions a week a plan may prescribe (two a day).
MAX_SESSIONS_PER_WEEK: Final[int] = 14
#: Most passes a session may have (as :data:`myoreach.services.sessions.MAX_PASSES`).
MAX_PASSES_PER_SESSION: Final[int] = 20
#: Longest plan [days] (a year and a day); a longer course is prescribed as several plans.
MAX_PLAN_DAYS: Final[int] = 366
#: Longest goal text [characters].
MAX_GOAL: Final[int] = 2000
#: Statuses of a session that ended (a session that took place has one of these).
_ENDED: Final[tuple[str, ...]] = ("completed", "stopped", "interrupted", "emergency_stopped")


class PlanRuleError(RuleError):
    """A plan request that breaks a rule; nothing was written."""


@dataclass(frozen=True)
class PlanFields:
    """A plan's prescription: mode (``open-loop`` / ``closed-loop``), task paths in the order
    they are taken, sessions per week, passes per session, first and last day (UTC dates,
    both included), the clinician's goal, and the assistance of its sessions
    (:class:`myoreach.tasks.assistance.AssistanceSettings` as a dict; ``None``: the
    paper's)."""

    mode: str
    paths: tuple[str, ...]
    sessions_per_week: int
    passes_per_session: int
    start_date: date
    end_date: date
    goal: str = ""
    assistance: dict[str, Any] | None = None


_FIELD_NAMES: Final[frozenset[str]] = frozenset(f.name for f in fields(PlanFields))


def _count(name: str, value: int, most: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
        raise PlanRuleError("invalid", f"{name} must be a whole number from 1 to {most}")
    return value


def check_plan(f: PlanFields) -> PlanFields:
    """The plan, checked whole (paths as a tuple, goal stripped).

    Raises:
        PlanRuleError: ``invalid``: unknown mode or path, no path or one twice, a dose
            outside 1..14 sessions a week or 1..20 passes, an end before the start, a plan
            longer than :data:`MAX_PLAN_DAYS`, a goal longer than :data:`MAX_GOAL`, an
            assistance that :func:`myoreach.tasks.assistance.assistance_from` refuses.
    """
    if f.mode not in SESSION_MODES:
        raise PlanRuleError("invalid", f"mode must be one of {', '.join(SESSION_MODES)}")
    paths = tuple(f.paths) if isinstance(f.paths, list | tuple) else ()
    if not paths:
        raise PlanRuleError("invalid", "a plan needs at least one task path")
    unknown = [p for p in paths if p not in PATH_NAMES]
    if unknown:
        raise PlanRuleError(
            "invalid", f"unknown path {unknown[0]!r}: paths are {', '.join(PATH_NAMES)}"
        )
    if len(set(paths)) != len(paths):
        raise PlanRuleError("invalid", "each path may appear once in a plan")
    _count("sessions_per_week", f.sessions_per_week, MAX_SESSIONS_PER_WEEK)
    _count("passes_per_session", f.passes_per_session, MAX_PASSES_PER_SESSION)
    for name in ("start_date", "end_date"):
        value = getattr(f, name)
        if not isinstance(value, date) or isinstance(value, datetime):
            raise PlanRuleError("invalid", f"{name} must be a date (YYYY-MM-DD)")
    if f.end_date < f.start_date:
        raise PlanRuleError("invalid", "the plan's end date is before its start date")
    if (f.end_date - f.start_date).days + 1 > MAX_PLAN_DAYS:
        raise PlanRuleError("invalid", f"a plan lasts at most {MAX_PLAN_DAYS} days")
    goal = f.goal.strip() if isinstance(f.goal, str) else None
    if goal is None or len(goal) > MAX_GOAL:
        raise PlanRuleError("invalid", f"goal must be a text of at most {MAX_GOAL} characters")
    try:
        assistance = None if f.assistance is None else assistance_from(f.assistance).as_dict()
    except ValueError as exc:
        raise PlanRuleError("invalid", f"assistance: {exc}") from None
    return replace(f, paths=paths, goal=goal, assistance=assistance)


def fields_of(plan: TreatmentPlan) -> PlanFields:
    """The stored plan's prescription."""
    return PlanFields(
        mode=plan.mode,
        paths=tuple(plan.paths),
        sessions_per_week=plan.sessions_per_week,
        passes_per_session=plan.passes_per_session,
        start_date=plan.start_date,
        end_date=plan.end_date,
        goal=plan.goal,
        assistance=plan.assistance,
    )


def _refuse_overlap(db: Session, patient_id: int, f: PlanFields, own_id: int | None) -> None:
    q = select(TreatmentPlan).where(
        TreatmentPlan.patient_id == patient_id,
        TreatmentPlan.start_date <= f.end_date,
        TreatmentPlan.end_date >= f.start_date,
    )
    if own_id is not None:
        q = q.where(TreatmentPlan.id != own_id)
    other = db.scalars(q.order_by(TreatmentPlan.start_date)).first()
    if other is not None:
        raise PlanRuleError(
            "conflict",
            f"the patient's plan {other.id} runs from {other.start_date} to {other.end_date}: "
            "plans may not overlap (end that plan earlier, or start this one after it)",
        )


def prescribe(db: Session, patient_id: int, f: PlanFields, *, actor: str) -> TreatmentPlan:
    """Store a new plan for the patient, audited ``plan_create`` by ``actor``.

    Raises:
        PlanRuleError: ``invalid`` (:func:`check_plan`), ``not_found`` (patient),
            ``conflict`` (it overlaps another plan of the patient).
        PatientRuleError: ``conflict``: the patient is archived.
    """
    f = check_plan(f)
    patient = db.get(Patient, patient_id)
    if patient is None:
        raise PlanRuleError("not_found", f"no patient {patient_id}")
    refuse_archived(patient, "a treatment plan")
    _refuse_overlap(db, patient_id, f, None)
    values = asdict(f)
    values["paths"] = list(f.paths)
    plan = TreatmentPlan(patient_id=patient_id, prescribed_by=actor[:64], **values)
    db.add(plan)
    db.commit()
    record_audit(db, actor[:64], "plan_create", f"patient/{patient_id}/plan/{plan.id}")
    return plan


def plan_or_error(db: Session, patient_id: int, plan_id: int) -> TreatmentPlan:
    """The patient's plan.

    Raises:
        PlanRuleError: ``not_found``: no such plan of this patient.
    """
    plan = db.get(TreatmentPlan, plan_id)
    if plan is None or plan.patient_id != patient_id:
        raise PlanRuleError("not_found", f"patient {patient_id} has no plan {plan_id}")
    return plan


def update_plan(
    db: Session, patient_id: int, plan_id: int, changes: Mapping[str, Any], *, actor: str
) -> TreatmentPlan:
    """Change the given fields of a plan (checked whole, with the unchanged ones), audited
    ``plan_update``. Sessions already given under it keep their plan.

    Raises:
        PlanRuleError: ``not_found``, ``invalid`` (an unknown field, or the changed plan
            breaks :func:`check_plan`), ``conflict`` (the new dates overlap another plan).
    """
    plan = plan_or_error(db, patient_id, plan_id)
    unknown = sorted(set(changes) - _FIELD_NAMES)
    if unknown:
        raise PlanRuleError("invalid", f"not a plan field: {', '.join(unknown)}")
    f = check_plan(replace(fields_of(plan), **dict(changes)))
    _refuse_overlap(db, patient_id, f, plan.id)
    for name, value in asdict(f).items():
        setattr(plan, name, list(value) if name == "paths" else value)
    db.commit()
    record_audit(db, actor[:64], "plan_update", f"patient/{patient_id}/plan/{plan.id}")
    return plan


def plans_of(db: Session, patient_id: int) -> Sequence[TreatmentPlan]:
    """The patient's plans, latest start first."""
    q = select(TreatmentPlan).where(TreatmentPlan.patient_id == patient_id)
    return db.scalars(q.order_by(TreatmentPlan.start_date.desc(), TreatmentPlan.id.desc())).all()


def plan_on(db: Session, patient_id: int, day: date) -> TreatmentPlan | None:
    """The patient's plan covering ``day`` (at most one: plans never overlap)."""
    q = select(TreatmentPlan).where(
        TreatmentPlan.patient_id == patient_id,
        TreatmentPlan.start_date <= day,
        TreatmentPlan.end_date >= day,
    )
    return db.scalars(q).first()


def utc_today() -> date:
    """Today's date in UTC (the day plans and sessions are counted in)."""
    return datetime.now(UTC).date()


def _day(s: TrainingSession) -> date:
    at = s.started_at or s.created_at
    return (at if at.tzinfo else at.replace(tzinfo=UTC)).astimezone(UTC).date()


@dataclass(frozen=True)
class GivenSession:
    """A session given under a plan: id, day (UTC), status, passes completed."""

    session_id: int
    day: date
    status: str
    passes_done: int

    @property
    def took_place(self) -> bool:
        """Ended with at least one completed pass."""
        return self.status in _ENDED and self.passes_done > 0


def given_sessions(db: Session, plan_id: int) -> list[GivenSession]:
    """The sessions given under the plan, oldest first, with their completed passes."""
    done = (
        select(Trial.session_id, func.count().label("n"))
        .where(Trial.status == "completed")
        .group_by(Trial.session_id)
        .subquery()
    )
    rows = db.execute(
        select(TrainingSession, func.coalesce(done.c.n, 0))
        .outerjoin(done, done.c.session_id == TrainingSession.id)
        .where(TrainingSession.plan_id == plan_id)
        .order_by(TrainingSession.created_at, TrainingSession.id)
    ).all()
    return [GivenSession(s.id, _day(s), s.status, int(n)) for s, n in rows]


@dataclass(frozen=True)
class PlanWeek:
    """One plan week: its days (both included), the sessions and passes prescribed, those
    that took place, and whether it is over (``ended``), under way or still to come."""

    index: int
    start: date
    end: date
    sessions_planned: int
    sessions_done: int
    passes_planned: int
    passes_done: int
    state: str
    """``ended``, ``current`` or ``coming``."""


@dataclass(frozen=True)
class Adherence:
    """A plan's adherence on ``today``: every week of the plan, the sessions counted over its
    ended weeks (:attr:`ratio` ``None`` before the first week ends) and the current week."""

    plan_id: int
    today: date
    weeks: tuple[PlanWeek, ...]
    sessions_planned_to_date: int
    sessions_done_to_date: int
    passes_planned_to_date: int
    passes_done_to_date: int

    @property
    def ratio(self) -> float | None:
        """Sessions that took place over sessions prescribed, in the ended weeks [0, 1]."""
        if self.sessions_planned_to_date == 0:
            return None
        return self.sessions_done_to_date / self.sessions_planned_to_date

    @property
    def current(self) -> PlanWeek | None:
        """The week under way (``None`` before the plan starts and after it ends)."""
        return next((w for w in self.weeks if w.state == "current"), None)


def week_dose(sessions_per_week: int, days: int) -> int:
    """Sessions prescribed in a plan week of ``days`` days (1..7): the weekly dose times
    ``days / 7``, rounded half up, at least 1."""
    return max(1, math.floor(sessions_per_week * days / 7 + 0.5))


def _took_place(db: Session, plan_id: int) -> list[GivenSession]:
    return [g for g in given_sessions(db, plan_id) if g.took_place]


def adherence(db: Session, plan: TreatmentPlan, today: date | None = None) -> Adherence:
    """The plan's adherence on ``today`` (default: today, UTC); see the module's rule."""
    return _adherence(plan, _took_place(db, plan.id), today or utc_today())


def _adherence(plan: TreatmentPlan, given: list[GivenSession], today: date) -> Adherence:
    """:func:`adherence` from the sessions that took place under the plan."""
    weeks: list[PlanWeek] = []
    start = plan.start_date
    k = 0
    while start <= plan.end_date:
        end = min(start + timedelta(days=6), plan.end_date)
        n = week_dose(plan.sessions_per_week, (end - start).days + 1)
        inside = [g for g in given if start <= g.day <= end]
        state = "ended" if end < today else ("current" if start <= today else "coming")
        weeks.append(
            PlanWeek(
                index=k,
                start=start,
                end=end,
                sessions_planned=n,
                sessions_done=len(inside),
                passes_planned=n * plan.passes_per_session,
                passes_done=sum(g.passes_done for g in inside),
                state=state,
            )
        )
        start, k = end + timedelta(days=1), k + 1
    ended = [w for w in weeks if w.state == "ended"]
    return Adherence(
        plan_id=plan.id,
        today=today,
        weeks=tuple(weeks),
        sessions_planned_to_date=sum(w.sessions_planned for w in ended),
        sessions_done_to_date=sum(min(w.sessions_done, w.sessions_planned) for w in ended),
        passes_planned_to_date=sum(w.passes_planned for w in ended),
        passes_done_to_date=sum(min(w.passes_done, w.passes_planned) for w in ended),
    )


@dataclass(frozen=True)
class Prescription:
    """The session a plan prescribes for a day: mode, the next path in the plan's turn,
    passes, the assistance (as the plan holds it; ``None``: the paper's), and how far the
    week is (sessions done of planned, the day's sessions)."""

    plan_id: int
    day: date
    mode: str
    path: str
    passes: int
    week_index: int
    sessions_done_this_week: int
    sessions_planned_this_week: int
    sessions_done_today: int
    assistance: dict[str, Any] | None = None

    @property
    def week_dose_met(self) -> bool:
        """This week's prescribed sessions have all taken place."""
        return self.sessions_done_this_week >= self.sessions_planned_this_week


def prescription(db: Session, patient_id: int, day: date | None = None) -> Prescription | None:
    """The session the patient's plan prescribes on ``day`` (default: today, UTC); ``None``
    when no plan covers the day. The path is the plan's next in turn: the paths are taken in
    their order, one session each, counting the sessions that took place under the plan."""
    today = day_of_plan(db, patient_id, day)
    return None if today is None else today.prescription


@dataclass(frozen=True)
class PlanDay:
    """A day under a plan: the plan, the session it prescribes, its adherence on the day."""

    plan: TreatmentPlan
    prescription: Prescription
    adherence: Adherence


def day_of_plan(db: Session, patient_id: int, day: date | None = None) -> PlanDay | None:
    """The plan covering ``day`` (default: today, UTC) with its prescription
    (:func:`prescription`) and adherence (:func:`adherence`), from one read of the sessions
    given under it; ``None`` when no plan covers the day."""
    day = day or utc_today()
    plan = plan_on(db, patient_id, day)
    if plan is None:
        return None
    took_place = _took_place(db, plan.id)
    a = _adherence(plan, took_place, day)
    week = next(w for w in a.weeks if w.start <= day <= w.end)
    rx = Prescription(
        plan_id=plan.id,
        day=day,
        mode=plan.mode,
        path=plan.paths[len(took_place) % len(plan.paths)],
        passes=plan.passes_per_session,
        week_index=week.index,
        sessions_done_this_week=week.sessions_done,
        sessions_planned_this_week=week.sessions_planned,
        sessions_done_today=sum(1 for g in took_place if g.day == day),
        assistance=plan.assistance,
    )
    return PlanDay(plan, rx, a)


def check_session_under_plan(
    db: Session, patient_id: int, plan_id: int, mode: str, path: str, day: date | None = None
) -> TreatmentPlan:
    """The plan a new session of the patient is given under, checked: the patient's, covering
    ``day`` (default: today, UTC), in the plan's mode, on one of its paths (the number of
    passes is the clinician's call on the day).

    Raises:
        PlanRuleError: ``not_found`` (no such plan of the patient), ``invalid`` (another
            day, mode or path than the plan's).
    """
    plan = plan_or_error(db, patient_id, plan_id)
    day = day or utc_today()
    if not plan.start_date <= day <= plan.end_date:
        raise PlanRuleError(
            "invalid", f"plan {plan.id} runs from {plan.start_date} to {plan.end_date}, not {day}"
        )
    if mode != plan.mode:
        raise PlanRuleError("invalid", f"plan {plan.id} prescribes {plan.mode}, not {mode}")
    if path not in plan.paths:
        raise PlanRuleError(
            "invalid", f"plan {plan.id} prescribes {', '.join(plan.paths)}, not {path}"
        )
    return plan
