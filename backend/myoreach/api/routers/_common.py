"""Helpers shared by the routers: lookups that answer 404, pagination parameters, the
station's 503 response."""

from __future__ import annotations

from typing import Annotated, Any, TypeVar

from fastapi import HTTPException, Path, Query
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from myoreach.api.deps import Principal
from myoreach.api.errors import ErrorBody
from myoreach.services.audit import record_audit
from myoreach.services.care_teams import may_see
from myoreach.storage import Patient, TrainingSession

T = TypeVar("T")

Offset = Annotated[int, Query(ge=0, le=1_000_000_000, description="Items to skip")]
Limit = Annotated[int, Query(ge=1, le=200, description="Page size")]
#: Largest id accepted in a path (32-bit signed: the ``Integer`` columns of PostgreSQL).
MAX_ID = 2**31 - 1
PatientId = Annotated[int, Path(ge=1, le=MAX_ID, description="Patient id")]
SessionId = Annotated[int, Path(ge=1, le=MAX_ID, description="Session id")]
UserId = Annotated[int, Path(ge=1, le=MAX_ID, description="Account id")]
PlanId = Annotated[int, Path(ge=1, le=MAX_ID, description="Treatment plan id")]
ConsentId = Annotated[int, Path(ge=1, le=MAX_ID, description="Consent id")]
#: OpenAPI entry of the 503 a station command answers when no station takes it.
UNAVAILABLE: dict[int | str, dict[str, Any]] = {
    503: {"model": ErrorBody, "description": "No station connected"}
}


def get_or_404(db: Session, model: type[T], obj_id: int, what: str) -> T:
    """The row ``obj_id`` of ``model`` or a 404 naming ``what``."""
    obj = db.get(model, obj_id) if 0 < obj_id <= MAX_ID else None
    if obj is None:
        raise HTTPException(404, f"{what} not found")
    return obj


def patient_or_404(db: Session, patient_id: int, who: Principal | None) -> Patient:
    """The patient, or 404 when there is none or ``who`` is not on its care team (a patient
    one may not see is answered as if it did not exist); ``who=None``: anyone's."""
    patient = get_or_404(db, Patient, patient_id, "patient")
    if who is not None and not may_see(db, who.user_id, who.role, patient.id):
        raise HTTPException(404, "patient not found")
    return patient


def session_or_404(db: Session, session_id: int, who: Principal | None) -> TrainingSession:
    """The session, or 404 when there is none or ``who`` may not see its patient;
    ``who=None``: anyone's (the emergency stop)."""
    s = get_or_404(db, TrainingSession, session_id, "session")
    if who is not None and not may_see(db, who.user_id, who.role, s.patient_id):
        raise HTTPException(404, "session not found")
    return s


def audit_read(db: Session, who: Principal, what: str, target: str) -> None:
    """Write one read of patient data (``what``: ``patient_read``, ``session_read``...) to the
    audit log."""
    record_audit(db, who.username, what, target)


def paginate(db: Session, query: Select[Any], offset: int, limit: int) -> tuple[list[Any], int]:
    """Rows ``offset .. offset+limit`` of ``query`` and the total row count."""
    total = db.scalar(select(func.count()).select_from(query.order_by(None).subquery())) or 0
    items = list(db.scalars(query.offset(offset).limit(limit)))
    return items, int(total)


def patient_read(db: Session, patient_id: int, who: Principal, what: str) -> Patient:
    """:func:`patient_or_404` for a read of the patient's data, written to the audit log as
    ``what`` (``patient_read``, ``scores_read``, ``progress_read``...)."""
    patient = patient_or_404(db, patient_id, who)
    audit_read(db, who, what, f"patient/{patient.id}")
    return patient


def session_read(db: Session, session_id: int, who: Principal, what: str) -> TrainingSession:
    """:func:`session_or_404` for a read of the session's data, written to the audit log."""
    s = session_or_404(db, session_id, who)
    audit_read(db, who, what, f"session/{s.id}")
    return s
