"""``/api/v1/patients/{id}/consents``: record, list and withdraw a patient's consents (a
treatment consent in force is needed before any session)."""

from __future__ import annotations

from fastapi import APIRouter

from myoreach.api.deps import DbSession, ReadPrincipal, WritePrincipal
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.routers._common import ConsentId, PatientId, patient_or_404, patient_read
from myoreach.api.schemas.consents import ConsentIn, ConsentOut, ConsentWithdrawal
from myoreach.services import consents

router = APIRouter(
    prefix="/patients/{patient_id}/consents", tags=["consents"], responses=AUTH_ERRORS
)


@router.post("", status_code=201)
def record_consent(
    patient_id: PatientId, body: ConsentIn, db: DbSession, who: WritePrincipal
) -> ConsentOut:
    """Record a consent the patient gave; audited ``consent_record``."""
    patient = patient_or_404(db, patient_id, who)
    f = consents.ConsentFields(body.given_on, tuple(body.scopes), body.note)
    return ConsentOut.model_validate(consents.record_consent(db, patient.id, f, actor=who.username))


@router.get("")
def list_consents(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> list[ConsentOut]:
    """The patient's consents, latest given first, withdrawn ones included."""
    patient_read(db, patient_id, who, "consents_read")
    return [ConsentOut.model_validate(c) for c in consents.consents_of(db, patient_id)]


@router.post(
    "/{consent_id}/withdraw",
    responses={409: {"model": ErrorBody, "description": "Already withdrawn"}},
)
def withdraw_consent(
    patient_id: PatientId,
    consent_id: ConsentId,
    body: ConsentWithdrawal,
    db: DbSession,
    who: WritePrincipal,
) -> ConsentOut:
    """Withdraw a consent from a day (default today); the record stays. Without a treatment
    consent in force, the patient gets no new session."""
    patient_or_404(db, patient_id, who)
    c = consents.withdraw_consent(db, patient_id, consent_id, on=body.on, actor=who.username)
    return ConsentOut.model_validate(c)
