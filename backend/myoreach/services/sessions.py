"""Sessions and their passes: the one set of rules the API, the station recorder, the CLI and
the dashboard all follow.

A session is planned (``planned``), started (``running``) and ends once, with one of
:data:`ENDED_STATUSES`; an ended session never changes status again (the first end wins, so
a Stop and a pass completing at the same moment cannot both be written). Each pass (a
``trials`` row) starts ``running`` and ends ``completed``, ``stopped`` or ``interrupted``
with its true status; its metrics are computed once, here (:func:`score_pass`), from the
robot samples of the pass, and stored only when every metric is a finite number. Means and
trends are built from completed passes only (:func:`completed_filter`).

Every function takes an open SQLAlchemy session, validates its input first (bad input
raises :class:`SessionRuleError` and writes nothing) and commits its own change.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike
from sqlalchemy import ColumnElement, select
from sqlalchemy.orm import Session

from myoreach.metrics import compute_metrics
from myoreach.services.audit import record_audit
from myoreach.services.consents import require_consent
from myoreach.services.errors import RuleError
from myoreach.services.patients import refuse_archived
from myoreach.services.plans import check_session_under_plan
from myoreach.storage import (
    SESSION_MODES,
    Patient,
    RobotSample,
    SessionEvent,
    TrainingSession,
    Trial,
    TrialMetrics,
)
from myoreach.tasks import PATH_NAMES, TaskPath, get_path
from myoreach.tasks.assistance import (
    AssistanceSettings,
    PassAssistance,
    assistance_from,
    check_pass_assistance,
)

#: Statuses a session ends with.
ENDED_STATUSES: Final[tuple[str, ...]] = (
    "completed",
    "stopped",
    "interrupted",
    "emergency_stopped",
)
#: Statuses a pass ends with.
PASS_END_STATUSES: Final[tuple[str, ...]] = ("completed", "stopped", "interrupted")
#: Most passes one session may plan.
MAX_PASSES: Final[int] = 20
#: The ``trial_metrics`` columns filled from :func:`score_pass` (all but the classifier's
#: accuracy, which a pass does not give).
SCORED_COLUMNS: Final[tuple[str, ...]] = (
    "smoothness",
    "range_deviation",
    "normalized_path_length",
    "sparc",
    "n_speed_peaks",
    "movement_time",
    "mean_speed",
    "max_speed",
)
#: Extra values of a pass kept in ``trial_metrics.extra``.
EXTRA_VALUES: Final[tuple[str, ...]] = (
    "range_error",
    "duration",
    "trajectory_length",
    "rms_distance",
    "n_samples",
)

class SessionRuleError(RuleError):
    """A session or pass request that breaks a rule; nothing was written (``kind`` as in
    :class:`~myoreach.services.errors.RuleError`)."""


@dataclass(frozen=True)
class PassOutcome:
    """A stored pass: its index, true status and metrics (``None``: not scored)."""

    index: int
    status: str
    metrics: dict[str, float] | None


def _now() -> datetime:
    return datetime.now(UTC)


def session_or_error(db: Session, session_id: int) -> TrainingSession:
    """The session row.

    Raises:
        SessionRuleError: ``not_found``.
    """
    s = db.get(TrainingSession, session_id)
    if s is None:
        raise SessionRuleError("not_found", f"no session {session_id}")
    return s


def check_plan(mode: str, path: str, passes: int) -> None:
    """Check a session's plan.

    Raises:
        SessionRuleError: ``invalid``: unknown mode or path, passes outside 1..20.
    """
    if mode not in SESSION_MODES:
        raise SessionRuleError("invalid", f"mode must be one of {', '.join(SESSION_MODES)}")
    if path not in PATH_NAMES:
        raise SessionRuleError("invalid", f"path must be one of {', '.join(PATH_NAMES)}")
    if isinstance(passes, bool) or not 1 <= int(passes) <= MAX_PASSES:
        raise SessionRuleError("invalid", f"passes must be 1..{MAX_PASSES}, got {passes}")


def plan_session(
    db: Session,
    *,
    patient_id: int,
    clinician_id: int | None,
    mode: str,
    path: str,
    passes: int = 1,
    station: dict[str, Any] | None = None,
    plan_id: int | None = None,
    assistance: dict[str, Any] | None = None,
    actor: str,
) -> TrainingSession:
    """Plan a session (status ``planned``), audited as ``session_create`` by ``actor``;
    ``plan_id``: the treatment plan it is given under (the patient's, covering today, in its
    mode and on one of its paths: :func:`myoreach.services.plans.check_session_under_plan`);
    ``assistance``: its path guidance and speed settings
    (:class:`~myoreach.tasks.assistance.AssistanceSettings` as a dict; ``None``: the plan's
    when given under one, else the paper's).

    Raises:
        SessionRuleError: ``not_found`` (patient), ``invalid`` (plan).
        PatientRuleError: ``conflict``: the patient is archived.
        ConsentRuleError: ``conflict``: no treatment consent in force.
        PlanRuleError: the session does not fit the treatment plan ``plan_id``.
    """
    check_plan(mode, path, passes)
    settings = check_assistance(assistance)
    patient = db.get(Patient, patient_id)
    if patient is None:
        raise SessionRuleError("not_found", f"no patient {patient_id}")
    refuse_archived(patient, "a new session")
    require_consent(db, patient)
    if plan_id is not None:
        under = check_session_under_plan(db, patient_id, plan_id, mode, path)
        if settings is None and under.assistance is not None:
            settings = assistance_from(under.assistance)
    s = TrainingSession(
        patient_id=patient_id,
        clinician_id=clinician_id,
        mode=mode,
        path=path,
        status="planned",
        planned_passes=int(passes),
        station=dict(station or {}),
        plan_id=plan_id,
        assistance=None if settings is None else settings.as_dict(),
    )
    db.add(s)
    db.commit()
    record_audit(db, actor[:64], "session_create", f"session/{s.id}")
    return s


def check_assistance(data: object) -> AssistanceSettings | None:
    """A session's submitted assistance, checked (``None`` stays ``None``).

    Raises:
        SessionRuleError: ``invalid``, with the reason.
    """
    if data is None:
        return None
    try:
        return assistance_from(data)
    except ValueError as exc:
        raise SessionRuleError("invalid", f"assistance: {exc}") from None


def session_assistance(s: TrainingSession) -> AssistanceSettings:
    """The session's assistance settings (the paper's when it has none stored)."""
    try:
        return assistance_from(s.assistance)
    except ValueError:  # a row written by hand: the paper's settings are the safe ones
        return assistance_from(None)


def elapsed(s: TrainingSession) -> float:
    """Seconds since the session started by the wall clock (0 before it started)."""
    if s.started_at is None:
        return 0.0
    start = s.started_at if s.started_at.tzinfo else s.started_at.replace(tzinfo=UTC)
    return max(0.0, (_now() - start).total_seconds())


def add_event(
    db: Session, session_id: int, kind: str, payload: dict[str, Any], t: float | None = None
) -> None:
    """Store one event of the session at session time ``t`` [s] (default: now by the wall
    clock since its start) and commit."""
    s = session_or_error(db, session_id)
    db.add(SessionEvent(session_id=session_id, t=elapsed(s) if t is None else t, kind=kind,
                        payload=payload))  # fmt: skip
    db.commit()


def check_startable(db: Session, session_id: int) -> TrainingSession:
    """The session, if it may start now.

    Raises:
        SessionRuleError: ``not_found``, or ``conflict`` when it is not ``planned``.
    """
    s = session_or_error(db, session_id)
    if s.status != "planned":
        raise SessionRuleError(
            "conflict", f"session is {s.status}, only a planned session can start"
        )
    return s


def mark_running(
    db: Session, session_id: int, *, actor: str, station: dict[str, Any] | None = None
) -> bool:
    """``planned`` → ``running`` (the station took the session), audited as
    ``session_start``; a session already running only gets ``station`` merged in (the
    station's session service and the API that asked it may both call this).

    Returns:
        Whether this call started it.

    Raises:
        SessionRuleError: ``not_found``; ``conflict`` when it has ended.
    """
    s = session_or_error(db, session_id)
    if s.status not in ("planned", "running"):
        raise SessionRuleError(
            "conflict", f"session is {s.status}, only a planned session can start"
        )
    s.station = {**(s.station or {}), **(station or {})}
    started = s.status == "planned"
    if started:
        s.status = "running"
        s.started_at = _now()
        db.add(SessionEvent(session_id=s.id, t=0.0, kind="started", payload={"by": actor[:64]}))
    db.commit()
    if started:
        record_audit(db, actor[:64], "session_start", f"session/{s.id}")
    return started


#: Longest session notes [characters] (as a patient's notes).
MAX_SESSION_NOTES: Final[int] = 10_000


def set_session_notes(db: Session, session_id: int, notes: str, *, actor: str) -> TrainingSession:
    """Replace the clinician's notes on a session (in any state: notes are often written
    after it ended), audited ``session_notes`` by ``actor``.

    Raises:
        SessionRuleError: ``not_found``; ``invalid`` unless a text of at most
            :data:`MAX_SESSION_NOTES` characters.
    """
    if not isinstance(notes, str) or len(notes.strip()) > MAX_SESSION_NOTES:
        raise SessionRuleError(
            "invalid", f"session notes must be a text of at most {MAX_SESSION_NOTES} characters"
        )
    s = session_or_error(db, session_id)
    s.notes = notes.strip()
    db.commit()
    record_audit(db, actor[:64], "session_notes", f"session/{s.id}")
    return s


def tag_station(db: Session, session_id: int, **info: Any) -> None:
    """Merge ``info`` into the session's station information (e.g. the recording station's
    id) and commit."""
    s = session_or_error(db, session_id)
    s.station = {**(s.station or {}), **info}
    db.commit()


def finish_session(db: Session, session_id: int, status: str, *, reason: str = "") -> bool:
    """End the session with ``status`` (once: an ended session keeps its first end).

    A pass still ``running`` ends ``interrupted`` (a session that ends with a pass open did
    not let it finish), scored from its stored robot samples. Whoever asked for a stop
    audits the request.

    Returns:
        Whether this call ended it (``False``: it had already ended).

    Raises:
        SessionRuleError: ``not_found``; ``invalid`` status.
    """
    if status not in ENDED_STATUSES:
        raise SessionRuleError("invalid", f"status must be one of {', '.join(ENDED_STATUSES)}")
    s = session_or_error(db, session_id)
    if s.status in ENDED_STATUSES:
        return False
    running = select(Trial).where(Trial.session_id == s.id, Trial.status == "running")
    for trial in list(db.scalars(running)):
        t, xy = stored_trajectory(db, s.id, trial.t_start, None)
        t_end = float(t[-1]) if t.size else float(trial.t_start or 0.0)
        why = reason or f"the session ended ({status})"
        end_pass(db, s.id, trial.index, "interrupted", t_end=t_end, reason=why, t=t, xy=xy)
    s.status = status
    s.ended_at = _now()
    s.end_reason = reason[:255]
    db.commit()
    return True


def begin_pass(
    db: Session,
    session_id: int,
    index: int,
    path: str,
    t_start: float,
    *,
    assistance: PassAssistance | None = None,
    note: str = "",
) -> int:
    """Store pass ``index`` as ``running`` from session time ``t_start`` [s], with its
    path guidance and speed (``None``: the paper's) and why they changed (``note``); its
    row id.

    Raises:
        SessionRuleError: ``not_found``; ``conflict`` when the session is not running or the
            pass exists; ``invalid`` path, index, guidance or speed.
    """
    s = session_or_error(db, session_id)
    if s.status != "running":
        raise SessionRuleError("conflict", f"session {session_id} is {s.status}, not running")
    if path not in PATH_NAMES or not 0 <= index < 1000 or not np.isfinite(t_start):
        raise SessionRuleError("invalid", f"bad pass {index} on {path!r} at {t_start}")
    existing = db.scalar(select(Trial).where(Trial.session_id == s.id, Trial.index == index))
    if existing is not None:
        raise SessionRuleError("conflict", f"pass {index} of session {session_id} exists")
    level = assistance or PassAssistance()
    try:
        check_pass_assistance(level.guidance, level.speed)
    except ValueError as exc:
        raise SessionRuleError("invalid", f"pass {index}: {exc}") from None
    trial = Trial(session_id=s.id, index=index, path=path, started_at=_now(), status="running",
                  t_start=float(t_start), guidance=float(level.guidance),
                  speed=float(level.speed), assistance_note=note[:255])  # fmt: skip
    db.add(trial)
    db.commit()
    return int(trial.id)


def score_pass(t: ArrayLike, xy: ArrayLike, path: TaskPath) -> dict[str, float] | None:
    """The stored metrics of a pass: times ``t`` (n,) [s], handle ``xy`` (n, 2) [m].

    Samples whose time does not increase are dropped. ``None`` when the pass cannot be
    scored: fewer than 3 samples, or a metric that is not a finite number (the handle never
    moved: smoothness and SPARC undefined). Otherwise the :data:`SCORED_COLUMNS` and the
    :data:`EXTRA_VALUES`.
    """
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    pp = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if tt.shape[0] != pp.shape[0]:
        raise ValueError(f"{tt.shape[0]} times for {pp.shape[0]} positions")
    keep = np.ones(tt.shape[0], dtype=bool)
    if tt.size:
        keep[1:] = tt[1:] > np.maximum.accumulate(tt)[:-1]
    tt, pp = tt[keep], pp[keep]
    try:
        m = compute_metrics(tt, pp, path)
    except ValueError:
        return None
    values = {name: float(getattr(m, name)) for name in (*SCORED_COLUMNS, *EXTRA_VALUES)}
    return values if all(np.isfinite(list(values.values()))) else None


def end_pass(
    db: Session,
    session_id: int,
    index: int,
    status: str,
    *,
    t_end: float,
    reason: str = "",
    t: ArrayLike | None = None,
    xy: ArrayLike | None = None,
) -> PassOutcome:
    """End pass ``index`` with its true ``status`` at session time ``t_end`` [s], scored from
    its robot samples (``t`` (n,) [s], ``xy`` (n, 2) [m]; default: the stored samples of the
    pass). A pass that was never begun is stored too (it ends with its status, unscored if
    it has no samples).

    Raises:
        SessionRuleError: ``not_found``; ``invalid`` status; ``conflict`` when the pass
            already ended.
    """
    if status not in PASS_END_STATUSES:
        raise SessionRuleError("invalid", f"status must be one of {', '.join(PASS_END_STATUSES)}")
    s = session_or_error(db, session_id)
    trial = db.scalar(select(Trial).where(Trial.session_id == s.id, Trial.index == index))
    if trial is None:
        trial = Trial(session_id=s.id, index=index, path=s.path, started_at=_now(),
                      status="running", t_start=float(t_end))  # fmt: skip
        db.add(trial)
        db.flush()
    if trial.status != "running":
        raise SessionRuleError("conflict", f"pass {index} already ended ({trial.status})")
    if t is None or xy is None:
        t, xy = stored_trajectory(db, session_id, trial.t_start, t_end)
    metrics = score_pass(t, xy, get_path(trial.path))
    trial.status = status
    trial.ended_at = _now()
    trial.t_end = float(t_end)
    trial.end_reason = reason[:255]
    if metrics is not None:
        trial.metrics = TrialMetrics(
            **{c: metrics[c] for c in SCORED_COLUMNS if c != "n_speed_peaks"},
            n_speed_peaks=int(metrics["n_speed_peaks"]),
            extra={k: metrics[k] for k in EXTRA_VALUES},
        )
    db.commit()
    return PassOutcome(index, status, metrics)


def stored_trajectory(
    db: Session, session_id: int, t_start: float | None, t_end: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The stored robot samples of a session between session times ``t_start`` and
    ``t_end`` [s] (open ends: ``None``): times (n,) [s] and handle (n, 2) [m]."""
    q = select(RobotSample.t, RobotSample.x, RobotSample.y).where(
        RobotSample.session_id == session_id
    )
    if t_start is not None:
        q = q.where(RobotSample.t >= t_start)
    if t_end is not None:
        q = q.where(RobotSample.t <= t_end)
    rows = db.execute(q.order_by(RobotSample.t, RobotSample.id)).all()
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    return arr[:, 0], arr[:, 1:]


def close_abandoned(
    db: Session, *, reason: str, station_id: str | None = None
) -> list[int]:
    """Close sessions left ``running`` by a crash as ``interrupted``, each open pass stored
    with its true status (``interrupted``) and scored from its stored robot samples.

    Args:
        reason: stored as the sessions' and passes' end reason.
        station_id: only sessions of this station (``station["station_id"]``); ``None``: all.

    Returns:
        The ids of the sessions closed.
    """
    closed: list[int] = []
    for s in list(db.scalars(select(TrainingSession).where(TrainingSession.status == "running"))):
        if station_id is not None and (s.station or {}).get("station_id") != station_id:
            continue
        finish_session(db, s.id, "interrupted", reason=reason)
        closed.append(int(s.id))
    return closed


def completed_filter() -> ColumnElement[bool]:
    """The SQL condition of the passes that enter means and trends: completed ones."""
    return Trial.status == "completed"


def pass_outcomes(db: Session, session_id: int) -> Sequence[PassOutcome]:
    """The stored passes of a session, by index, with their metrics."""
    out = []
    for trial in db.scalars(
        select(Trial).where(Trial.session_id == session_id).order_by(Trial.index)
    ):
        m = trial.metrics
        metrics = None if m is None else {c: float(getattr(m, c)) for c in SCORED_COLUMNS}
        out.append(PassOutcome(trial.index, trial.status, metrics))
    return out
