"""``/api/v1/sessions``: plan, read, start, stop and emergency-stop sessions; trials; export.

Every command is first recorded (session row and a ``session_events`` row), then forwarded
to the station through :class:`myoreach.api.station.StationClient`.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

import anyio.from_thread
from fastapi import APIRouter, HTTPException, Path, Query, Request
from fastapi.responses import FileResponse, StreamingResponse
from sqlalchemy import select
from starlette.background import BackgroundTask

from myoreach.api.audit_log import record_audit
from myoreach.api.deps import (
    DbSession,
    ExportPrincipal,
    ReadPrincipal,
    SettingsDep,
    StationDep,
    WritePrincipal,
    get_session_factory,
)
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.export import (
    ExportError,
    edf_temp_file,
    iter_session_csv,
    iter_session_json,
    write_session_edf,
)
from myoreach.api.routers._common import (
    MAX_ID,
    UNAVAILABLE,
    SessionId,
    patient_or_404,
    session_or_404,
)
from myoreach.api.schemas.sessions import SessionCreate, SessionOut, TrialOut
from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.storage import SessionEvent, TrainingSession, Trial

router = APIRouter(prefix="/sessions", tags=["sessions"], responses=AUTH_ERRORS)
_log = logging.getLogger("myoreach.api")

_ENDED = ("completed", "stopped", "interrupted", "emergency_stopped")
_CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"model": ErrorBody, "description": "Not allowed in the session's state"}
}


def _now() -> datetime:
    return datetime.now(UTC)


def _elapsed(s: TrainingSession) -> float:
    """Seconds since the session started (0 before it started)."""
    if s.started_at is None:
        return 0.0
    start = s.started_at if s.started_at.tzinfo else s.started_at.replace(tzinfo=UTC)
    return max(0.0, (_now() - start).total_seconds())


def _event(s: TrainingSession, kind: str, payload: dict[str, Any]) -> SessionEvent:
    return SessionEvent(session_id=s.id, t=_elapsed(s), kind=kind, payload=payload)


@router.post("", status_code=201)
def create_session(body: SessionCreate, db: DbSession, who: WritePrincipal) -> SessionOut:
    """Plan a session (status ``planned``) for a patient, mode and path."""
    patient_or_404(db, body.patient_id)
    s = TrainingSession(
        patient_id=body.patient_id,
        clinician_id=who.user_id,
        mode=body.mode,
        path=body.path,
        status="planned",
        station={"options": body.options},
    )
    db.add(s)
    db.commit()
    record_audit(db, who.username, "session_create", f"session/{s.id}")
    return SessionOut.model_validate(s)


@router.get("/{session_id}")
def read_session(session_id: SessionId, db: DbSession, who: ReadPrincipal) -> SessionOut:
    """One session."""
    return SessionOut.model_validate(session_or_404(db, session_id))


@router.post("/{session_id}/start", responses={**_CONFLICT, **UNAVAILABLE})
def start_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Start a planned session on the station. 503 when no station is connected (the
    session stays ``planned``; the attempt is kept as a session event)."""
    s = session_or_404(db, session_id)
    if s.status != "planned":
        raise HTTPException(409, f"session is {s.status}, only a planned session can start")
    db.add(_event(s, "start_requested", {"by": who.username}))
    db.commit()
    command = StartCommand(
        session_id=s.id,
        patient_id=s.patient_id,
        mode=s.mode,
        path=s.path,
        options=dict(s.station.get("options", {})),
    )
    try:
        info = anyio.from_thread.run(station.start_session, command)
    except StationUnavailableError as exc:
        db.add(_event(s, "start_failed", {"reason": str(exc)}))
        db.commit()
        raise HTTPException(503, str(exc)) from None
    s.status = "running"
    s.started_at = _now()
    s.station = {**s.station, **info}
    db.add(_event(s, "started", {}))
    db.commit()
    record_audit(db, who.username, "session_start", f"session/{s.id}")
    return SessionOut.model_validate(s)


@router.post("/{session_id}/stop", responses=_CONFLICT)
def stop_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Stop a planned or running session: marked ``stopped`` whether or not a station
    answers."""
    s = session_or_404(db, session_id)
    if s.status in _ENDED:
        raise HTTPException(409, f"session already {s.status}")
    s.status = "stopped"
    s.ended_at = _now()
    db.add(_event(s, "stop_requested", {"by": who.username}))
    db.commit()
    try:
        anyio.from_thread.run(station.stop_session, s.id)
    except StationUnavailableError as exc:
        db.add(_event(s, "station_unreachable", {"command": "stop", "reason": str(exc)}))
        db.commit()
    record_audit(db, who.username, "session_stop", f"session/{s.id}")
    return SessionOut.model_validate(s)


@router.post("/{session_id}/emergency-stop")
def emergency_stop(
    session_id: SessionId, db: DbSession, who: ReadPrincipal, station: StationDep
) -> SessionOut:
    """Emergency stop (any authenticated user may press it). Always forwarded to the
    station; a session not yet ended is marked ``emergency_stopped``."""
    s = session_or_404(db, session_id)
    if s.status not in _ENDED:
        s.status = "emergency_stopped"
        s.ended_at = _now()
    db.add(_event(s, "emergency_stop", {"by": who.username}))
    db.commit()
    try:
        anyio.from_thread.run(station.emergency_stop, s.id)
    except StationUnavailableError as exc:
        _log.warning("emergency stop of a session not forwarded: %s", exc)
        db.add(_event(s, "station_unreachable", {"command": "emergency_stop", "reason": str(exc)}))
        db.commit()
    record_audit(db, who.username, "session_emergency_stop", f"session/{s.id}")
    return SessionOut.model_validate(s)


@router.get("/{session_id}/trials")
def list_trials(session_id: SessionId, db: DbSession, who: ReadPrincipal) -> list[TrialOut]:
    """The session's trials with their metrics, by index."""
    session_or_404(db, session_id)
    rows = db.scalars(select(Trial).where(Trial.session_id == session_id).order_by(Trial.index))
    return [TrialOut.model_validate(t) for t in rows]


@router.get("/{session_id}/trials/{index}")
def read_trial(
    session_id: SessionId,
    index: Annotated[int, Path(ge=0, le=MAX_ID)],
    db: DbSession,
    who: ReadPrincipal,
) -> TrialOut:
    """One trial of the session by its index."""
    session_or_404(db, session_id)
    trial = db.scalar(select(Trial).where(Trial.session_id == session_id, Trial.index == index))
    if trial is None:
        raise HTTPException(404, "trial not found")
    return TrialOut.model_validate(trial)


ExportFormat = Literal["csv", "json", "edf"]
_MEDIA = {"csv": "text/csv", "json": "application/json", "edf": "application/octet-stream"}


@router.get(
    "/{session_id}/export",
    response_class=StreamingResponse,
    response_model=None,
    responses={
        200: {"content": {m: {} for m in _MEDIA.values()}, "description": "The export file"}
    },
)
def export_session(
    session_id: SessionId,
    request: Request,
    db: DbSession,
    who: ExportPrincipal,
    settings: SettingsDep,
    format: Annotated[ExportFormat, Query(description="csv, json or edf")] = "csv",
) -> StreamingResponse | FileResponse:
    """Export a session: CSV or JSON of robot trajectory, forces, intents, events and trial
    metrics, or EDF+ of the raw EMG (muscle labels; intents and trials as annotations).
    Streamed from the database in bounded memory; every export is written to the audit log."""
    s = session_or_404(db, session_id)
    record_audit(db, who.username, "export", f"session/{s.id}", {"format": format})
    filename = f"session-{s.id}.{format}"
    headers = {"Content-Disposition": f'attachment; filename="{filename}"'}
    factory = get_session_factory(request)
    page = settings.export_page_rows
    if format == "edf":
        path = edf_temp_file()
        try:
            write_session_edf(db, s, path, page=page)
        except ExportError as exc:
            path.unlink(missing_ok=True)
            raise HTTPException(404, str(exc)) from None
        except BaseException:
            path.unlink(missing_ok=True)
            raise
        return FileResponse(
            path,
            media_type=_MEDIA["edf"],
            filename=filename,
            background=BackgroundTask(path.unlink, missing_ok=True),
        )
    snapshot = TrainingSession(
        **{
            c: getattr(s, c)
            for c in (
                "id",
                "patient_id",
                "clinician_id",
                "mode",
                "path",
                "status",
                "started_at",
                "ended_at",
                "station",
                "created_at",
            )
        }
    )

    def body() -> Any:
        with factory() as own_db:  # the request's session closes before streaming ends
            if format == "csv":
                yield from iter_session_csv(own_db, session_id, page)
            else:
                yield from iter_session_json(own_db, snapshot, page)

    return StreamingResponse(body(), media_type=_MEDIA[format], headers=headers)
