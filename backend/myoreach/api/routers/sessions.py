"""``/api/v1/sessions``: plan, read, start, stop, pause, resume and emergency-stop sessions;
passes (trials); export.

The rules (which status may follow which, how a pass is scored) are the services layer's
(:mod:`myoreach.services.sessions`); the router validates the request, calls the service or
forwards the command to the station through :class:`myoreach.api.station.StationClient`,
and answers. The station's session service runs a started session's passes and ends it.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Annotated, Any, Literal

import anyio.from_thread
from fastapi import APIRouter, HTTPException, Path, Query, Request, Response
from fastapi.responses import FileResponse, StreamingResponse
from sqlalchemy import select
from starlette.background import BackgroundTask

from myoreach.api.deps import (
    DbSession,
    ExportPrincipal,
    Principal,
    ReadPrincipal,
    SettingsDep,
    StationDep,
    WritePrincipal,
    get_session_factory,
)
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.routers._common import (
    MAX_ID,
    UNAVAILABLE,
    SessionId,
    patient_or_404,
    session_or_404,
    session_read,
)
from myoreach.api.schemas.sessions import SessionCreate, SessionNotes, SessionOut, TrialOut
from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.services import reports
from myoreach.services import sessions as services
from myoreach.services.audit import record_audit
from myoreach.services.export import (
    ExportError,
    authorize_export,
    edf_temp_file,
    iter_session_csv,
    iter_session_json,
    write_session_edf,
)
from myoreach.services.reports import PDF_MEDIA_TYPE
from myoreach.services.sessions import ENDED_STATUSES, SessionRuleError
from myoreach.storage import TrainingSession, Trial

router = APIRouter(prefix="/sessions", tags=["sessions"], responses=AUTH_ERRORS)
_log = logging.getLogger("myoreach.api")

_CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"model": ErrorBody, "description": "Not allowed in the session's state"}
}


def _fresh(db: DbSession, session_id: int, who: Principal | None) -> SessionOut:
    """The session as stored now (the station's session service writes it too)."""
    db.expire_all()
    return SessionOut.model_validate(session_or_404(db, session_id, who))


@router.post("", status_code=201)
def create_session(body: SessionCreate, db: DbSession, who: WritePrincipal) -> SessionOut:
    """Plan a session (status ``planned``) for a patient: mode, path and number of passes."""
    patient_or_404(db, body.patient_id, who)  # one's care team's patients only
    s = services.plan_session(
        db, patient_id=body.patient_id, clinician_id=who.user_id, mode=body.mode,
        path=body.path, passes=body.passes, station={"options": body.options},
        plan_id=body.plan_id, actor=who.username,
        assistance=None if body.assistance is None else body.assistance.model_dump(),
    )  # fmt: skip
    return SessionOut.model_validate(s)


@router.get("/{session_id}")
def read_session(session_id: SessionId, db: DbSession, who: ReadPrincipal) -> SessionOut:
    """One session."""
    return SessionOut.model_validate(session_read(db, session_id, who, "session_read"))


@router.put("/{session_id}/notes")
def set_notes(
    session_id: SessionId, body: SessionNotes, db: DbSession, who: WritePrincipal
) -> SessionOut:
    """Replace the clinician's notes on the session (in any state), audited
    ``session_notes``."""
    s = session_or_404(db, session_id, who)
    return SessionOut.model_validate(services.set_session_notes(db, s.id, body.notes,
                                                                actor=who.username))  # fmt: skip


@router.post("/{session_id}/start", responses={**_CONFLICT, **UNAVAILABLE})
def start_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Start a planned session on the station; it runs its passes and ends by itself. 503
    when no station takes it (the session stays ``planned``; the attempt is kept as a session
    event)."""
    session_or_404(db, session_id, who)
    s = services.check_startable(db, session_id)
    services.add_event(db, s.id, "start_requested", {"by": who.username})
    command = StartCommand(
        session_id=s.id, patient_id=s.patient_id, mode=s.mode, path=s.path,
        passes=s.planned_passes, by=who.username,
        options=dict((s.station or {}).get("options", {})),
    )  # fmt: skip
    try:
        info = anyio.from_thread.run(station.start_session, command)
    except StationUnavailableError as exc:
        services.add_event(db, s.id, "start_failed", {"reason": str(exc)})
        raise HTTPException(503, str(exc)) from None
    db.expire_all()
    with contextlib.suppress(SessionRuleError):  # the station may have ended it already
        services.mark_running(db, session_id, actor=who.username, station=info)
    return _fresh(db, session_id, who)


def _end_here(db: DbSession, session_id: int, status: str, reason: str) -> None:
    """End the session in the database when no station did it."""
    db.expire_all()
    services.finish_session(db, session_id, status, reason=reason)


@router.post("/{session_id}/stop", responses=_CONFLICT)
def stop_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Stop a planned or running session: the running pass is stored ``stopped`` with its
    metrics, the session ``stopped``, whether or not a station answers."""
    s = session_or_404(db, session_id, who)
    if s.status in ENDED_STATUSES:
        raise HTTPException(409, f"session already {s.status}")
    services.add_event(db, s.id, "stop_requested", {"by": who.username})
    record_audit(db, who.username, "session_stop", f"session/{s.id}")
    ended = False
    if s.status == "running":
        try:
            ended = anyio.from_thread.run(station.stop_session, s.id, who.username)
        except StationUnavailableError as exc:
            services.add_event(db, s.id, "station_unreachable",
                               {"command": "stop", "reason": str(exc)})  # fmt: skip
    if not ended:
        _end_here(db, s.id, "stopped", f"stopped by {who.username}")
    return _fresh(db, session_id, who)


@router.post("/{session_id}/emergency-stop")
def emergency_stop(
    session_id: SessionId, db: DbSession, who: ReadPrincipal, station: StationDep
) -> SessionOut:
    """Emergency stop (any authenticated user may press it, for any session: safety is not
    limited to one's care team). Always forwarded to the
    station first; a session not yet ended is marked ``emergency_stopped`` (its running pass
    ``interrupted``)."""
    s = session_or_404(db, session_id, None)
    ended = False
    try:
        ended = anyio.from_thread.run(station.emergency_stop, s.id, who.username)
    except StationUnavailableError as exc:
        _log.warning("emergency stop of a session not forwarded: %s", exc)
        services.add_event(db, s.id, "emergency_stop", {"by": who.username})
        services.add_event(db, s.id, "station_unreachable",
                           {"command": "emergency_stop", "reason": str(exc)})  # fmt: skip
    else:
        services.add_event(db, s.id, "emergency_stop", {"by": who.username})
    record_audit(db, who.username, "session_emergency_stop", f"session/{s.id}")
    if not ended:
        db.expire_all()
        if session_or_404(db, session_id, None).status not in ENDED_STATUSES:
            _end_here(db, s.id, "emergency_stopped", f"emergency stop by {who.username}")
    return _fresh(db, session_id, None)


def _running_or_409(db: DbSession, session_id: int, who: Principal) -> TrainingSession:
    s = session_or_404(db, session_id, who)
    if s.status != "running":
        raise HTTPException(409, f"session is {s.status}, not running")
    return s


@router.post("/{session_id}/pause", responses={**_CONFLICT, **UNAVAILABLE})
def pause_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Pause a running session: the arm holds still and the pass's clock stops."""
    s = _running_or_409(db, session_id, who)
    try:
        anyio.from_thread.run(station.pause, s.id, who.username)
    except StationUnavailableError as exc:
        raise HTTPException(503, str(exc)) from None
    record_audit(db, who.username, "session_pause", f"session/{s.id}")
    return _fresh(db, session_id, who)


@router.post("/{session_id}/resume", responses={**_CONFLICT, **UNAVAILABLE})
def resume_session(
    session_id: SessionId, db: DbSession, who: WritePrincipal, station: StationDep
) -> SessionOut:
    """Resume a paused session (also one the station paused when its dashboard was lost)."""
    s = _running_or_409(db, session_id, who)
    try:
        anyio.from_thread.run(station.resume, s.id, who.username)
    except StationUnavailableError as exc:
        raise HTTPException(503, str(exc)) from None
    record_audit(db, who.username, "session_resume", f"session/{s.id}")
    return _fresh(db, session_id, who)


@router.get("/{session_id}/trials")
def list_trials(session_id: SessionId, db: DbSession, who: ReadPrincipal) -> list[TrialOut]:
    """The session's trials with their metrics, by index."""
    session_read(db, session_id, who, "trials_read")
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
    session_read(db, session_id, who, "trials_read")
    trial = db.scalar(select(Trial).where(Trial.session_id == session_id, Trial.index == index))
    if trial is None:
        raise HTTPException(404, "trial not found")
    return TrialOut.model_validate(trial)


@router.get(
    "/{session_id}/report.pdf",
    response_class=Response,
    responses={200: {"content": {PDF_MEDIA_TYPE: {}}, "description": "Printable PDF report"}},
)
def session_report(session_id: SessionId, db: DbSession, who: ExportPrincipal) -> Response:
    """A printable PDF of the session: patient code, date, duration, path, mode, status;
    each pass's metrics under plain names next to the paper's values; the hand's
    trajectories over the path. Audited like an export (``report``)."""
    s = session_or_404(db, session_id, who)
    pdf = reports.session_report_pdf(db, s.id, actor=who.username)
    name = f"session-{s.id}-report.pdf"
    return Response(pdf, media_type=PDF_MEDIA_TYPE,
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip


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
    Streamed from the database in bounded memory. The patient's data-export consent must be
    in force (409 otherwise); every attempt, allowed or refused, is written to the audit
    log."""
    s = session_or_404(db, session_id, who)
    authorize_export(db, s, actor=who.username, fmt=format)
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
