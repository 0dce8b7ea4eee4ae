"""``/api/v1/models``: the classifier registry (list, which are active, activate one)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from sqlalchemy import ColumnElement, or_, select

from myoreach.api.deps import DbSession, Principal, ReadPrincipal, WritePrincipal
from myoreach.api.errors import AUTH_ERRORS
from myoreach.api.routers._common import MAX_ID, Limit, Offset, get_or_404, paginate
from myoreach.api.schemas.common import Page
from myoreach.api.schemas.models import ClassifierModelOut
from myoreach.services.audit import record_audit
from myoreach.services.care_teams import may_see, visible_patients
from myoreach.storage import ClassifierModel, Patient, activate_classifier

router = APIRouter(prefix="/models", tags=["models"], responses=AUTH_ERRORS)


def _visible(who: Principal) -> ColumnElement[bool]:
    """Models of the patients ``who`` may see (and those of no patient)."""
    patients = select(Patient.id).where(visible_patients(who.user_id, who.role))
    return or_(ClassifierModel.patient_id.is_(None), ClassifierModel.patient_id.in_(patients))


PatientFilter = Annotated[int | None, Query(ge=1, le=MAX_ID, description="Patient id")]
Region = Literal["L", "M", "R"]


@router.get("")
def list_models(
    db: DbSession,
    who: ReadPrincipal,
    patient_id: PatientFilter = None,
    region: Region | None = None,
    offset: Offset = 0,
    limit: Limit = 50,
) -> Page[ClassifierModelOut]:
    """Registered classifiers, newest first, optionally of one patient and region."""
    q = select(ClassifierModel).where(_visible(who))
    if patient_id is not None:
        q = q.where(ClassifierModel.patient_id == patient_id)
    if region is not None:
        q = q.where(ClassifierModel.region == region)
    q = q.order_by(ClassifierModel.created_at.desc(), ClassifierModel.id.desc())
    items, total = paginate(db, q, offset, limit)
    return Page[ClassifierModelOut](
        items=[ClassifierModelOut.model_validate(m) for m in items],
        total=total,
        offset=offset,
        limit=limit,
    )


@router.get("/active")
def active_models(
    db: DbSession, who: ReadPrincipal, patient_id: PatientFilter = None
) -> list[ClassifierModelOut]:
    """The active classifiers (at most one per patient and region)."""
    q = select(ClassifierModel).where(ClassifierModel.active.is_(True), _visible(who))
    if patient_id is not None:
        q = q.where(ClassifierModel.patient_id == patient_id)
    q = q.order_by(ClassifierModel.patient_id, ClassifierModel.region)
    return [ClassifierModelOut.model_validate(m) for m in db.scalars(q)]


@router.post("/{model_id}/activate")
def activate_model(
    model_id: Annotated[int, Path(ge=1, le=MAX_ID)], db: DbSession, who: WritePrincipal
) -> ClassifierModelOut:
    """Make a model the active one of its patient and region (the previous one is
    deactivated)."""
    row = get_or_404(db, ClassifierModel, model_id, "model")
    if row.patient_id is not None and not may_see(db, who.user_id, who.role, row.patient_id):
        raise HTTPException(404, "model not found")
    model = activate_classifier(db, model_id)
    record_audit(db, who.username, "model_activate", f"model/{model.id}")
    return ClassifierModelOut.model_validate(model)
