"""``/api/v1/patients``: create, list, read, update, archive and restore; clinical scores;
calibrations."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response
from sqlalchemy import select

from myoreach.api.deps import (
    AdminPrincipal,
    DbSession,
    ExportPrincipal,
    ReadPrincipal,
    WritePrincipal,
)
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.routers._common import (
    Limit,
    Offset,
    PatientId,
    UserId,
    audit_read,
    paginate,
    patient_or_404,
    patient_read,
)
from myoreach.api.schemas.accounts import AccountOut
from myoreach.api.schemas.common import Page
from myoreach.api.schemas.patients import (
    CalibrationIn,
    CalibrationOut,
    PatientCreate,
    PatientOut,
    PatientUpdate,
    ScoreIn,
    ScoreOut,
)
from myoreach.api.schemas.sessions import SessionOut
from myoreach.services import calibrations, patients, reports
from myoreach.services.care_teams import CareTeamError, assign, team, unassign, visible_patients
from myoreach.services.consents import ConsentFields
from myoreach.services.progress import ProgressOut, patient_progress, progress_png
from myoreach.services.reports import PDF_MEDIA_TYPE
from myoreach.storage import Calibration, Patient, TrainingSession

router = APIRouter(prefix="/patients", tags=["patients"], responses=AUTH_ERRORS)


@router.post(
    "", status_code=201, responses={409: {"model": ErrorBody, "description": "Code already used"}}
)
def create_patient(body: PatientCreate, db: DbSession, who: WritePrincipal) -> PatientOut:
    """Register a patient under a pseudonymous code, with optional clinical scores and the
    consent given at registration (a treatment consent is needed before any session); the
    creator joins its care team."""
    c = body.consent
    patient = patients.create_patient(
        db,
        body.code,
        patients.PatientFields(**body.model_dump(exclude={"code", "scores", "consent"})),
        actor=who.username,
        creator_id=who.user_id,
        scores=[patients.ScoreFields(**s.model_dump()) for s in body.scores],
        consent=None if c is None else ConsentFields(c.given_on, tuple(c.scopes), c.note),
    )
    return PatientOut.model_validate(patient)


@router.get("")
def list_patients(
    db: DbSession,
    who: ReadPrincipal,
    offset: Offset = 0,
    limit: Limit = 50,
    archived: Annotated[
        bool, Query(description="list the archived patients too (default: active only)")
    ] = False,
) -> Page[PatientOut]:
    """The patients one may see (one's care teams'; an admin: all), by id, one page at a
    time; archived ones only with ``archived=true``."""
    q = select(Patient).where(visible_patients(who.user_id, who.role)).order_by(Patient.id)
    if not archived:
        q = q.where(Patient.archived_at.is_(None))
    items, total = paginate(db, q, offset, limit)
    audit_read(db, who, "patients_list", f"patients?offset={offset}&limit={limit}")
    return Page[PatientOut](
        items=[PatientOut.model_validate(p) for p in items], total=total, offset=offset, limit=limit
    )


@router.get("/{patient_id}")
def read_patient(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> PatientOut:
    """One patient with its clinical scores."""
    return PatientOut.model_validate(patient_read(db, patient_id, who, "patient_read"))


@router.patch("/{patient_id}")
def update_patient(
    patient_id: PatientId, body: PatientUpdate, db: DbSession, who: WritePrincipal
) -> PatientOut:
    """Change the given fields of a patient (the code never changes)."""
    patient = patient_or_404(db, patient_id, who)
    changed = patients.update_patient(
        db, patient.id, body.model_dump(exclude_unset=True), actor=who.username
    )
    return PatientOut.model_validate(changed)


@router.post(
    "/{patient_id}/archive",
    responses={409: {"model": ErrorBody, "description": "Already archived, or a session open"}},
)
def archive_patient(patient_id: PatientId, db: DbSession, who: WritePrincipal) -> PatientOut:
    """Archive the patient: every record stays; it is listed only with ``archived=true`` and
    gets no new session or plan until restored. 409 while one of its sessions is planned or
    running."""
    patient = patient_or_404(db, patient_id, who)
    return PatientOut.model_validate(patients.archive_patient(db, patient.id, actor=who.username))


@router.post(
    "/{patient_id}/restore",
    responses={409: {"model": ErrorBody, "description": "The patient is not archived"}},
)
def restore_patient(patient_id: PatientId, db: DbSession, who: WritePrincipal) -> PatientOut:
    """Make an archived patient active again."""
    patient = patient_or_404(db, patient_id, who)
    return PatientOut.model_validate(patients.restore_patient(db, patient.id, actor=who.username))


@router.post("/{patient_id}/scores", status_code=201)
def add_score(patient_id: PatientId, body: ScoreIn, db: DbSession, who: WritePrincipal) -> ScoreOut:
    """Add a clinical score (e.g. FMA-UE) with its date."""
    patient = patient_or_404(db, patient_id, who)
    score = patients.add_score(
        db, patient.id, patients.ScoreFields(**body.model_dump()), actor=who.username
    )
    return ScoreOut.model_validate(score)


@router.get("/{patient_id}/scores")
def list_scores(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> list[ScoreOut]:
    """The patient's clinical scores, oldest first."""
    return [
        ScoreOut.model_validate(s) for s in patient_read(db, patient_id, who, "scores_read").scores
    ]


@router.get("/{patient_id}/sessions")
def list_sessions(
    patient_id: PatientId, db: DbSession, who: ReadPrincipal, offset: Offset = 0, limit: Limit = 50
) -> Page[SessionOut]:
    """The patient's sessions, newest first."""
    patient_read(db, patient_id, who, "sessions_read")
    q = (
        select(TrainingSession)
        .where(TrainingSession.patient_id == patient_id)
        .order_by(TrainingSession.created_at.desc(), TrainingSession.id.desc())
    )
    items, total = paginate(db, q, offset, limit)
    return Page[SessionOut](
        items=[SessionOut.model_validate(s) for s in items], total=total, offset=offset, limit=limit
    )


@router.post("/{patient_id}/calibrations", status_code=201)
def add_calibration(
    patient_id: PatientId, body: CalibrationIn, db: DbSession, who: WritePrincipal
) -> CalibrationOut:
    """Store an MVC calibration (one value per channel, same order as the names)."""
    patient = patient_or_404(db, patient_id, who)
    values = calibrations.check_calibration(
        body.mvc, body.channel_names, body.fs, body.estimated_channels
    )
    cal = calibrations.add_calibration(db, patient.id, values, actor=who.username)
    return CalibrationOut.model_validate(cal)


@router.get("/{patient_id}/calibrations")
def list_calibrations(
    patient_id: PatientId, db: DbSession, who: ReadPrincipal
) -> list[CalibrationOut]:
    """The patient's calibrations, newest first."""
    patient_read(db, patient_id, who, "calibrations_read")
    rows = db.scalars(
        select(Calibration)
        .where(Calibration.patient_id == patient_id)
        .order_by(Calibration.created_at.desc(), Calibration.id.desc())
    )
    return [CalibrationOut.model_validate(c) for c in rows]


@router.get("/{patient_id}/progress")
def read_progress(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> ProgressOut:
    """Per path and mode: session dates with the mean smoothness, range deviation,
    normalised path length, SPARC and classifier accuracy of their trials, and the trend."""
    patient_read(db, patient_id, who, "progress_read")
    return patient_progress(db, patient_id)


@router.get(
    "/{patient_id}/progress.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "PNG chart"}},
)
def progress_chart(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> Response:
    """The progress of :func:`read_progress` as a PNG chart."""
    patient_read(db, patient_id, who, "progress_read")
    return Response(progress_png(patient_progress(db, patient_id)), media_type="image/png")


@router.get(
    "/{patient_id}/report.pdf",
    response_class=Response,
    responses={200: {"content": {PDF_MEDIA_TYPE: {}}, "description": "Printable PDF report"}},
)
def patient_report(
    patient_id: PatientId,
    db: DbSession,
    who: ExportPrincipal,
    date_from: Annotated[
        dt.date | None, Query(alias="from", description="first day (UTC), YYYY-MM-DD")
    ] = None,
    date_to: Annotated[
        dt.date | None, Query(alias="to", description="last day (UTC), YYYY-MM-DD")
    ] = None,
) -> Response:
    """A printable PDF of the patient over the period (both days included; default: all):
    demographics, sessions with their means, progress charts with trends, clinical scores,
    notes. Audited like an export (``report``)."""
    patient = patient_or_404(db, patient_id, who)
    pdf = reports.patient_report_pdf(
        db, patient.id, reports.Period(date_from, date_to), actor=who.username
    )
    name = f"patient-{patient.code}-report.pdf"
    return Response(pdf, media_type=PDF_MEDIA_TYPE,
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip


@router.get("/{patient_id}/clinicians")
def list_care_team(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> list[AccountOut]:
    """The patient's care team: the clinicians who may see and treat the patient."""
    patient_read(db, patient_id, who, "care_team_read")
    return [AccountOut.model_validate(u) for u in team(db, patient_id)]


@router.put(
    "/{patient_id}/clinicians/{user_id}",
    status_code=204,
    responses={404: {"model": ErrorBody, "description": "No such patient or account"}},
)
def assign_clinician(
    patient_id: PatientId, user_id: UserId, db: DbSession, who: AdminPrincipal
) -> Response:
    """Put an account on the patient's care team (admins; idempotent)."""
    try:
        assign(db, patient_id, user_id, who.username)
    except CareTeamError as exc:
        raise HTTPException(404, str(exc)) from None
    return Response(status_code=204)


@router.delete("/{patient_id}/clinicians/{user_id}", status_code=204)
def unassign_clinician(
    patient_id: PatientId, user_id: UserId, db: DbSession, who: AdminPrincipal
) -> Response:
    """Take an account off the patient's care team (admins; idempotent)."""
    patient_or_404(db, patient_id, who)
    unassign(db, patient_id, user_id, who.username)
    return Response(status_code=204)
