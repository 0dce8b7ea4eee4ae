"""Dashboard access to the patient store (:mod:`myoreach.storage`): patients, sessions, trials.

Plain frozen dataclasses leave this module, never ORM objects, so the GUI threads never touch
a database session. Bad input raises :class:`RecordError` and writes nothing.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import func, insert, or_, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload, sessionmaker

from myoreach.metrics.guide import PATH_TITLES
from myoreach.recording import Recording, save_recording
from myoreach.services import consents, patients, plans, reports, sessions
from myoreach.services.audit import record_audit
from myoreach.services.care_teams import may_see, visible_patients
from myoreach.services.consents import ConsentFields
from myoreach.services.errors import RuleError
from myoreach.services.export.access import authorize_export
from myoreach.services.export.csv_export import iter_session_csv
from myoreach.services.export.edf_export import ExportError, edf_temp_file, write_session_edf
from myoreach.services.export.json_export import iter_session_json
from myoreach.services.patients import PatientFields, ScoreFields
from myoreach.services.progress import ProgressOut, patient_progress
from myoreach.services.sessions import SessionRuleError
from myoreach.storage.assets import RecordingRow
from myoreach.storage.emg_chunks import EmgChunkError, make_emg_chunk
from myoreach.storage.people import Patient
from myoreach.storage.sessions import TrainingSession, Trial
from myoreach.storage.timeseries import RobotSample
from myoreach.tasks.assistance import PAPER_ASSISTANCE

#: Metric columns shown at the end of a trial and across sessions, in display order.
METRIC_NAMES: tuple[str, ...] = (
    "smoothness",
    "range_deviation",
    "normalized_path_length",
    "sparc",
)


#: The API's export formats (``GET /sessions/{id}/export?format=``), same writers.
ExportFormat = Literal["csv", "json", "edf"]
EXPORT_FORMATS: tuple[ExportFormat, ...] = ("csv", "json", "edf")


@dataclass(frozen=True)
class RobotSampleRow:
    """One recorded handle sample: time [s], position (x, y) [m], intent 0..8, safety state."""

    t: float
    x: float
    y: float
    intent: int
    safety_state: str


class RecordError(ValueError):
    """Invalid or conflicting patient/session data; nothing was written."""


@dataclass(frozen=True, kw_only=True)
class PatientInput(PatientFields):
    """A new patient from the dashboard's form: its code and its fields."""

    code: str


@dataclass(frozen=True)
class PatientSummary:
    """One row of the patients list."""

    id: int
    code: str
    age: int | None
    sex: str
    affected_side: str
    diagnosis: str
    n_sessions: int
    archived: bool = False


@dataclass(frozen=True)
class ScoreRow:
    """A clinical score: instrument (e.g. ``FMA-UE``), value, assessment date."""

    instrument: str
    value: float
    date: date


@dataclass(frozen=True)
class TrialRow:
    """A finished trial with its metrics (dimensionless except where stated), its path
    guidance (0..1) and speed factor (``None``: stored before they were kept, the published
    0 and 1) and why they changed from the pass before (assist-as-needed)."""

    session_id: int
    index: int
    path: str
    mode: str
    started_at: datetime | None
    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    guidance: float | None = None
    speed: float | None = None
    assistance_note: str = ""


@dataclass(frozen=True)
class SessionRow:
    """A past session: id, start (UTC; ``None``: never started), path, mode, status, how
    long it ran [s] (``None``: not ended), passes completed of planned, the treatment plan it
    was given under, the clinician's notes."""

    session_id: int
    started_at: datetime | None
    path: str
    mode: str
    status: str
    duration_s: float | None
    passes_done: int
    passes_planned: int
    plan_id: int | None
    notes: str


def _session_row(s: TrainingSession) -> SessionRow:
    start, end = s.started_at, s.ended_at
    return SessionRow(
        session_id=s.id,
        started_at=start,
        path=s.path,
        mode=s.mode,
        status=s.status,
        duration_s=None if start is None or end is None else (end - start).total_seconds(),
        passes_done=sum(t.status == "completed" for t in s.trials),
        passes_planned=s.planned_passes,
        plan_id=s.plan_id,
        notes=s.notes,
    )


@dataclass(frozen=True)
class PatientDetail:
    """Everything the patient page shows."""

    patient: PatientSummary
    height_cm: float | None
    weight_kg: float | None
    notes: str
    scores: tuple[ScoreRow, ...]
    trials: tuple[TrialRow, ...]
    sessions: tuple[SessionRow, ...] = ()


def _summary(p: Patient, n_sessions: int) -> PatientSummary:
    return PatientSummary(
        id=p.id,
        code=p.code,
        age=p.age,
        sex=p.sex,
        affected_side=p.affected_side,
        diagnosis=p.diagnosis,
        n_sessions=n_sessions,
        archived=p.archived_at is not None,
    )


@dataclass(frozen=True)
class ConsentRow:
    """A recorded consent: id, day given, scopes, note, who recorded it, day withdrawn."""

    id: int
    given_on: date
    scopes: tuple[str, ...]
    note: str
    recorded_by: str
    withdrawn_on: date | None


@dataclass(frozen=True)
class Treatment:
    """A patient's treatment on a day: the plan covering it (``None``: none), the session it
    prescribes, its adherence so far, and the next plan to come."""

    plan: plans.PlanFields | None
    plan_id: int | None
    prescription: plans.Prescription | None
    adherence: plans.Adherence | None
    next_plan: plans.PlanFields | None


@dataclass(frozen=True)
class Viewer:
    """Who is looking: the logged-in account's id, name and role. A clinician sees only the
    patients of their care teams (:mod:`myoreach.services.care_teams`); an admin all."""

    user_id: int
    username: str
    role: str


class PatientRecords:
    """Reads and writes patients, sessions and trial metrics through ``session_factory``.

    The methods that take a ``viewer`` apply the care-team rule and audit the read;
    ``viewer=None`` is the station's own access (the session runner, tests).
    """

    def __init__(self, session_factory: sessionmaker[Session]) -> None:
        self._factory = session_factory

    @property
    def session_factory(self) -> sessionmaker[Session]:
        """The database sessions these records use."""
        return self._factory

    def _check(self, db: Session, viewer: Viewer | None, patient_id: int, what: str) -> None:
        """RecordError unless ``viewer`` may see the patient; audits the read as ``what``."""
        self._refuse_unseen(db, viewer, patient_id)
        if viewer is not None:
            record_audit(db, viewer.username[:64], what, f"patient/{patient_id}",
                         {"via": "dashboard"})  # fmt: skip

    def list_patients(
        self, search: str = "", viewer: Viewer | None = None, include_archived: bool = False
    ) -> list[PatientSummary]:
        """Patients whose code or diagnosis contains ``search`` (case-insensitive), by code;
        those of ``viewer``'s care teams only; the archived ones only with
        ``include_archived``."""
        n_sessions = (
            select(func.count(TrainingSession.id))
            .where(TrainingSession.patient_id == Patient.id)
            .scalar_subquery()
        )
        stmt = select(Patient, n_sessions).order_by(Patient.code)
        if not include_archived:
            stmt = stmt.where(Patient.archived_at.is_(None))
        if viewer is not None:
            stmt = stmt.where(visible_patients(viewer.user_id, viewer.role))
        if search.strip():
            pattern = f"%{search.strip()}%"
            stmt = stmt.where(or_(Patient.code.ilike(pattern), Patient.diagnosis.ilike(pattern)))
        with self._factory() as db:
            return [_summary(p, int(n)) for p, n in db.execute(stmt).all()]

    def create_patient(
        self,
        new: PatientInput,
        actor: str = "dashboard",
        creator_id: int | None = None,
        consent: ConsentFields | None = None,
    ) -> PatientSummary:
        """Register a patient by the rules of :mod:`myoreach.services.patients` (audited as
        ``actor``; account ``creator_id`` joins its care team), with the ``consent`` given
        at registration (a treatment consent is needed before its first session);
        :class:`RecordError` on an invalid field or consent or a taken code, with nothing
        written."""
        with self._factory() as db:
            try:
                created = patients.create_patient(
                    db, new.code, new, actor=actor, creator_id=creator_id, consent=consent
                )
            except RuleError as e:
                raise RecordError(str(e)) from e
            return _summary(created, 0)

    def record_consent(
        self, patient_id: int, consent: ConsentFields, actor: str, viewer: Viewer | None = None
    ) -> None:
        """Record a consent the patient gave (audited ``consent_record``);
        :class:`RecordError` on a bad consent or a patient ``viewer`` may not see."""
        with self._change(viewer, patient_id) as db:
            consents.record_consent(db, patient_id, consent, actor=actor)

    def withdraw_consent(
        self, patient_id: int, consent_id: int, actor: str, viewer: Viewer | None = None
    ) -> None:
        """Withdraw a consent from today (audited ``consent_withdraw``); the record stays."""
        with self._change(viewer, patient_id) as db:
            consents.withdraw_consent(db, patient_id, consent_id, actor=actor)

    def consents(self, patient_id: int, viewer: Viewer | None = None) -> list[ConsentRow]:
        """The patient's consents, latest given first (audited ``consents_read``)."""
        with self._factory() as db:
            self._check(db, viewer, patient_id, "consents_read")
            rows = consents.consents_of(db, patient_id)
            return [
                ConsentRow(c.id, c.given_on, tuple(c.scopes), c.note, c.recorded_by, c.withdrawn_on)
                for c in rows
            ]

    def add_score(
        self,
        patient_id: int,
        instrument: str,
        value: float,
        on: date,
        actor: str = "dashboard",
        viewer: Viewer | None = None,
    ) -> None:
        """Record a clinical score (e.g. ``FMA-UE``) of a patient, audited as ``actor``;
        :class:`RecordError` on bad input or a patient ``viewer`` may not see."""
        with self._change(viewer, patient_id) as db:
            patients.add_score(db, patient_id, ScoreFields(instrument, value, on), actor=actor)

    def set_archived(
        self, patient_id: int, archived: bool, actor: str, viewer: Viewer | None = None
    ) -> None:
        """Archive (``archived``) or restore a patient by the rules of
        :mod:`myoreach.services.patients` (audited as ``actor``); :class:`RecordError` when
        refused (a session not ended, already so) or a patient ``viewer`` may not see."""
        with self._change(viewer, patient_id) as db:
            change = patients.archive_patient if archived else patients.restore_patient
            change(db, patient_id, actor=actor)

    def update_patient(
        self,
        patient_id: int,
        changes: dict[str, object],
        actor: str,
        viewer: Viewer | None = None,
    ) -> None:
        """Change the given fields of a patient by the rules of
        :mod:`myoreach.services.patients` (the code never changes; audited as ``actor``);
        :class:`RecordError` on an invalid field or a patient ``viewer`` may not see, with
        nothing changed."""
        with self._change(viewer, patient_id) as db:
            patients.update_patient(db, patient_id, changes, actor=actor)

    def set_notes(
        self, patient_id: int, notes: str, actor: str, viewer: Viewer | None = None
    ) -> None:
        """Replace the patient's notes (free text, at most 10,000 characters), audited as
        ``actor`` (``patient_update``); :class:`RecordError` on bad input or a patient
        ``viewer`` may not see."""
        with self._change(viewer, patient_id) as db:
            patients.update_patient(db, patient_id, {"notes": notes}, actor=actor)

    def set_session_notes(
        self, session_id: int, notes: str, actor: str, viewer: Viewer | None = None
    ) -> None:
        """Replace the clinician's notes on a session (audited ``session_notes``);
        :class:`RecordError` on too long a text or a session ``viewer`` may not see."""
        with self._factory() as db:
            s = db.get(TrainingSession, session_id)
            if s is None:
                raise RecordError(f"no session {session_id}")
            self._refuse_unseen(db, viewer, s.patient_id)
            try:
                sessions.set_session_notes(db, session_id, notes, actor=actor)
            except RuleError as e:
                raise RecordError(str(e)) from e

    def prescribe_plan(
        self, patient_id: int, plan: plans.PlanFields, actor: str, viewer: Viewer | None = None
    ) -> int:
        """Prescribe a treatment plan by the rules of :mod:`myoreach.services.plans`
        (audited as ``actor``); its id. :class:`RecordError` on a bad or overlapping plan or
        a patient ``viewer`` may not see, with nothing written."""
        with self._change(viewer, patient_id) as db:
            return int(plans.prescribe(db, patient_id, plan, actor=actor).id)

    def end_plan(
        self, patient_id: int, plan_id: int, last_day: date, actor: str,
        viewer: Viewer | None = None,
    ) -> None:  # fmt: skip
        """End the plan early: ``last_day`` becomes its end date (audited ``plan_update``);
        :class:`RecordError` on a day before the plan's start or a plan ``viewer`` may not
        see."""
        with self._change(viewer, patient_id) as db:
            plans.update_plan(db, patient_id, plan_id, {"end_date": last_day}, actor=actor)

    def treatment(
        self, patient_id: int, viewer: Viewer | None = None, day: date | None = None
    ) -> Treatment:
        """The patient's plan covering ``day`` (default today, UTC) with its prescription and
        adherence, and the next plan to come (audited ``plans_read``)."""
        day = day or plans.utc_today()
        with self._factory() as db:
            self._check(db, viewer, patient_id, "plans_read")
            today = plans.day_of_plan(db, patient_id, day)
            coming = [p for p in plans.plans_of(db, patient_id) if p.start_date > day]
            return Treatment(
                plan=None if today is None else plans.fields_of(today.plan),
                plan_id=None if today is None else today.plan.id,
                prescription=None if today is None else today.prescription,
                adherence=None if today is None else today.adherence,
                next_plan=None if not coming else plans.fields_of(coming[-1]),
            )

    @contextmanager
    def _change(self, viewer: Viewer | None, patient_id: int) -> Iterator[Session]:
        """A database session for a change of the patient by the services: refused first
        unless ``viewer`` may see the patient; a broken rule (:class:`~myoreach.services.
        errors.RuleError`, nothing written) becomes :class:`RecordError` with its message."""
        with self._factory() as db:
            self._refuse_unseen(db, viewer, patient_id)
            try:
                yield db
            except RuleError as e:
                raise RecordError(str(e)) from e

    def _refuse_unseen(self, db: Session, viewer: Viewer | None, patient_id: int) -> None:
        """RecordError unless ``viewer`` (None: the station itself) may see the patient."""
        if viewer is not None and not may_see(db, viewer.user_id, viewer.role, patient_id):
            raise RecordError(f"no patient with id {patient_id}")

    def detail(self, patient_id: int, viewer: Viewer | None = None) -> PatientDetail:
        """Demographics, clinical scores, all past sessions and their trials of a patient."""
        with self._factory() as db:
            p = db.get(Patient, patient_id, options=[selectinload(Patient.scores)])
            if p is None:
                raise RecordError(f"no patient with id {patient_id}")
            self._check(db, viewer, patient_id, "patient_read")
            sessions = db.scalars(
                select(TrainingSession)
                .where(TrainingSession.patient_id == patient_id)
                .options(selectinload(TrainingSession.trials).selectinload(Trial.metrics))
                .order_by(TrainingSession.id)
            ).all()
            trials = tuple(
                TrialRow(
                    session_id=s.id,
                    index=t.index,
                    path=t.path,
                    mode=s.mode,
                    started_at=t.started_at,
                    status=t.status,
                    metrics=(
                        {m: float(getattr(t.metrics, m)) for m in METRIC_NAMES}
                        if t.metrics is not None
                        else {}
                    ),
                    guidance=t.guidance,
                    speed=t.speed,
                    assistance_note=t.assistance_note,
                )
                for s in sessions
                for t in s.trials
            )
            return PatientDetail(
                patient=_summary(p, len(sessions)),
                height_cm=p.height_cm,
                weight_kg=p.weight_kg,
                notes=p.notes,
                scores=tuple(ScoreRow(s.instrument, s.value, s.date) for s in p.scores),
                trials=trials,
                sessions=tuple(_session_row(s) for s in sessions),
            )

    def start_session(
        self,
        patient_id: int,
        clinician_id: int | None,
        mode: str,
        path: str,
        actor: str = "dashboard",
        passes: int = 1,
        plan_id: int | None = None,
    ) -> int:
        """Plan a session and start it at once (the in-process station takes it); its id.
        Audited as created and started (:mod:`myoreach.services.sessions`); ``plan_id``: the
        treatment plan it is given under. The in-process station runs the published session
        (no path guidance, speed 1), so that is what is stored, whatever the plan says.

        Raises:
            RecordError: no such patient, a bad plan, or one that does not fit the treatment
                plan; nothing is written.
        """
        with self._factory() as db:
            try:
                s = sessions.plan_session(
                    db, patient_id=patient_id, clinician_id=clinician_id, mode=mode, path=path,
                    passes=passes, station={"source": "myoreach_dashboard"}, plan_id=plan_id,
                    assistance=PAPER_ASSISTANCE.as_dict(), actor=actor,
                )  # fmt: skip
                sessions.mark_running(db, s.id, actor=actor)
            except RuleError as e:
                raise RecordError(str(e)) from e
            return int(s.id)

    def plan_session(
        self,
        patient_id: int,
        clinician_id: int | None,
        mode: str,
        path: str,
        actor: str,
        passes: int = 1,
        plan_id: int | None = None,
        assistance: dict[str, Any] | None = None,
    ) -> int:
        """Plan a session for the live station (status ``planned``: the station's session
        service starts it); its id. ``plan_id``: the treatment plan it is given under;
        ``assistance``: path guidance and speed (``None``: the plan's, else the published
        session's).

        Raises:
            RecordError: no such patient, a bad plan, or one that does not fit the treatment
                plan; nothing is written.
        """
        with self._factory() as db:
            try:
                s = sessions.plan_session(
                    db, patient_id=patient_id, clinician_id=clinician_id, mode=mode, path=path,
                    passes=passes, station={"source": "myoreach_dashboard"}, plan_id=plan_id,
                    assistance=assistance, actor=actor,
                )  # fmt: skip
            except RuleError as e:
                raise RecordError(str(e)) from e
            return int(s.id)

    def begin_pass(self, session_id: int, index: int, path: str, t_start: float) -> None:
        """Store pass ``index`` as running from session time ``t_start`` [s]."""
        with self._factory() as db:
            try:
                sessions.begin_pass(db, session_id, index, path, t_start)
            except SessionRuleError as e:
                raise RecordError(str(e)) from e

    def end_pass(
        self,
        session_id: int,
        index: int,
        status: str,
        t_end: float,
        reason: str,
        t: NDArray[np.float64],
        xy: NDArray[np.float64],
    ) -> dict[str, float] | None:
        """Store the pass's true status and its metrics scored from ``t`` (n,) [s] and
        ``xy`` (n, 2) [m] (the services' one rule); the metrics, ``None`` if unscored."""
        with self._factory() as db:
            try:
                out = sessions.end_pass(db, session_id, index, status, t_end=t_end,
                                        reason=reason, t=t, xy=xy)  # fmt: skip
            except SessionRuleError as e:
                raise RecordError(str(e)) from e
        if out.metrics is None:
            return None
        return {c: out.metrics[c] for c in sessions.SCORED_COLUMNS}

    def add_robot_samples(self, session_id: int, samples: Sequence[RobotSampleRow]) -> None:
        """Store handle samples of a session (``robot_samples`` table) in one insert."""
        if not samples:
            return
        with self._factory() as db:
            db.execute(
                insert(RobotSample),
                [
                    {
                        "session_id": session_id,
                        "t": r.t,
                        "x": r.x,
                        "y": r.y,
                        "intent": r.intent,
                        "safety_state": r.safety_state,
                    }
                    for r in samples
                ],
            )
            db.commit()

    def session_choices(self, patient_id: int) -> list[tuple[int, str]]:
        """The patient's sessions, newest first, each with a label naming it by date, path,
        mode and status: ``#12 · 2026-03-02 09:30 UTC · Circle, closed-loop · completed``."""
        with self._factory() as db:
            rows = db.execute(
                select(TrainingSession.id, TrainingSession.started_at,
                       TrainingSession.created_at, TrainingSession.path,
                       TrainingSession.mode, TrainingSession.status)
                .where(TrainingSession.patient_id == patient_id)
                .order_by(TrainingSession.id.desc())
            ).all()  # fmt: skip
        out = []
        for sid, started, created, path, mode, status in rows:
            when = started or created
            when = when.replace(tzinfo=UTC) if when.tzinfo is None else when.astimezone(UTC)
            day = when.strftime("%Y-%m-%d %H:%M UTC")
            title = PATH_TITLES.get(path, path)
            out.append((sid, f"#{sid} · {day} · {title}, {mode} · {status.replace('_', ' ')}"))
        return out

    def report_pdf(
        self, patient_id: int, session_id: int | None, actor: str, viewer: Viewer | None = None
    ) -> bytes:
        """A printable PDF (:mod:`myoreach.services.reports`) of one of the patient's sessions,
        or of the patient over all dates (``session_id=None``), audited as ``actor``.

        Raises:
            RecordError: a patient ``viewer`` may not see, or a session not the patient's.
        """
        with self._factory() as db:
            self._refuse_unseen(db, viewer, patient_id)
            try:
                if session_id is None:
                    return reports.patient_report_pdf(db, patient_id, actor=actor)
                s = db.get(TrainingSession, session_id)
                if s is None or s.patient_id != patient_id:
                    raise RecordError(f"no session {session_id} of this patient")
                return reports.session_report_pdf(db, session_id, actor=actor)
            except reports.ReportError as e:
                raise RecordError(str(e)) from e

    def save_protocol_recording(self, patient_id: int, rec: Recording, directory: Path) -> Path:
        """Write ``rec`` (.npz, the project's format) under ``directory`` and register it in
        the ``recordings`` table (kind ``protocol``); returns the file path."""
        with self._factory() as db:
            if db.get(Patient, patient_id) is None:
                raise RecordError(f"no patient with id {patient_id}")
            stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
            path = (
                directory
                / f"patient_{patient_id}"
                / (f"protocol_{rec.region}_{rec.force_level:g}N_{stamp}.npz")
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            save_recording(path, rec)
            db.add(
                RecordingRow(
                    patient_id=patient_id,
                    kind="protocol",
                    region=rec.region,
                    force_level=rec.force_level,
                    recorded_on=datetime.now(UTC).date(),
                    fs=rec.fs,
                    channel_names=list(rec.channel_names),
                    n_samples=rec.n_samples,
                    file_path=str(path),
                )
            )
            db.commit()
            return path

    def progress(self, patient_id: int, viewer: Viewer | None = None) -> ProgressOut:
        """The API's progress of a patient: session means and trends per (path, mode)."""
        with self._factory() as db:
            if db.get(Patient, patient_id) is None:
                raise RecordError(f"no patient with id {patient_id}")
            self._check(db, viewer, patient_id, "progress_read")
            return patient_progress(db, patient_id)

    def export_session(
        self, session_id: int, fmt: ExportFormat, actor: str, viewer: Viewer | None = None
    ) -> bytes:
        """The session in one of the API's export formats, with the API's writers: CSV or
        JSON of the trajectory, intents, events and metrics, or EDF+ of the raw EMG.

        The API's rule (:func:`~myoreach.services.export.authorize_export`): the patient's
        data-export consent must be in force, and every attempt on an existing session is
        audited (``export`` before the file, or ``export_refused``).

        Raises:
            RecordError: unknown format or session, no data-export consent in force, or
                (EDF) no EMG recorded for it.
        """
        if fmt not in EXPORT_FORMATS:
            raise RecordError(f"format must be one of {', '.join(EXPORT_FORMATS)}")
        with self._factory() as db:
            session = db.get(TrainingSession, session_id)
            if session is None or (
                viewer is not None
                and not may_see(db, viewer.user_id, viewer.role, session.patient_id)
            ):
                raise RecordError(f"no session with id {session_id}")
            try:
                authorize_export(db, session, actor=actor, fmt=fmt)
            except RuleError as e:
                raise RecordError(str(e)) from e
            if fmt == "csv":
                return "".join(iter_session_csv(db, session_id)).encode()
            if fmt == "json":
                return "".join(iter_session_json(db, session)).encode()
            path = edf_temp_file()
            try:
                write_session_edf(db, session, path)
                return path.read_bytes()
            except ExportError as e:
                raise RecordError(str(e)) from e
            finally:
                path.unlink(missing_ok=True)

    def add_emg_chunk(
        self, session_id: int, seq: int, t0: float, fs: float, data: NDArray[np.float32]
    ) -> None:
        """Store one block of a session's raw EMG, (n_samples, n_channels) [V], first sample
        at ``t0`` [s], ``seq`` from 0 (the ``emg_chunks`` table, as the live recorder does).

        Raises:
            RecordError: bad block (shape, rate) or a taken ``seq``; nothing is written.
        """
        try:
            row = make_emg_chunk(data, seq=seq, t0=t0, fs=fs, session_id=session_id)
        except EmgChunkError as e:
            raise RecordError(str(e)) from e
        with self._factory() as db:
            db.add(row)
            try:
                db.commit()
            except IntegrityError as e:
                db.rollback()
                raise RecordError(f"EMG chunk {seq} of session {session_id}: {e.orig}") from e

    def audit(self, actor: str, action: str, target: str) -> None:
        """Append one entry to the audit log (``actor`` did ``action`` to ``target``)."""
        with self._factory() as db:
            record_audit(db, actor[:64], action, target)

    def finish_session(
        self, session_id: int, status: str, actor: str = "dashboard", reason: str = ""
    ) -> None:
        """End the session (once) with ``status`` (``completed``, ``stopped``,
        ``emergency_stopped``, ...); a stop or emergency stop is audited as ``actor``."""
        with self._factory() as db:
            try:
                sessions.finish_session(db, session_id, status, reason=reason)
            except SessionRuleError as e:
                raise RecordError(str(e)) from e
            action = {"stopped": "session_stop", "emergency_stopped": "session_emergency_stop"}
            if status in action:
                record_audit(db, actor[:64], action[status], f"session/{session_id}")
