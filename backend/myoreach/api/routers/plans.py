"""``/api/v1/patients/{id}/plans``: prescribe and change treatment plans, the day's
prescribed session, adherence (prescribed against done)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Query

from myoreach.api.deps import DbSession, ReadPrincipal, WritePrincipal
from myoreach.api.errors import AUTH_ERRORS, ErrorBody
from myoreach.api.routers._common import PatientId, PlanId, patient_or_404, patient_read
from myoreach.api.schemas.plans import (
    AdherenceOut,
    PlanIn,
    PlanOut,
    PlanUpdate,
    PrescriptionOut,
)
from myoreach.services import plans

router = APIRouter(prefix="/patients/{patient_id}/plans", tags=["plans"], responses=AUTH_ERRORS)

#: A day (UTC) the answer is about; default today.
Day = Annotated[dt.date | None, Query(description="a day (UTC), YYYY-MM-DD; default today")]


@router.post(
    "",
    status_code=201,
    responses={409: {"model": ErrorBody, "description": "Overlaps another plan of the patient"}},
)
def prescribe(patient_id: PatientId, body: PlanIn, db: DbSession, who: WritePrincipal) -> PlanOut:
    """Prescribe a treatment plan; a patient's plans may not overlap in dates."""
    patient = patient_or_404(db, patient_id, who)
    f = plans.PlanFields(**{**body.model_dump(), "paths": tuple(body.paths)})
    return PlanOut.model_validate(plans.prescribe(db, patient.id, f, actor=who.username))


@router.get("")
def list_plans(patient_id: PatientId, db: DbSession, who: ReadPrincipal) -> list[PlanOut]:
    """The patient's plans, latest start first."""
    patient_read(db, patient_id, who, "plans_read")
    return [PlanOut.model_validate(p) for p in plans.plans_of(db, patient_id)]


@router.get(
    "/today", responses={404: {"model": ErrorBody, "description": "No plan covers the day"}}
)
def todays_session(
    patient_id: PatientId, db: DbSession, who: ReadPrincipal, day: Day = None
) -> PrescriptionOut:
    """The session the plan covering the day prescribes (mode, the next path in turn,
    passes) with the week's progress; 404 when no plan covers the day."""
    patient_read(db, patient_id, who, "plans_read")
    rx = plans.prescription(db, patient_id, day)
    if rx is None:
        raise plans.PlanRuleError("not_found", f"no plan covers {day or plans.utc_today()}")
    return PrescriptionOut.of(rx)


@router.get("/{plan_id}")
def read_plan(patient_id: PatientId, plan_id: PlanId, db: DbSession, who: ReadPrincipal) -> PlanOut:
    """One plan of the patient."""
    patient_read(db, patient_id, who, "plans_read")
    return PlanOut.model_validate(plans.plan_or_error(db, patient_id, plan_id))


@router.patch(
    "/{plan_id}",
    responses={409: {"model": ErrorBody, "description": "Overlaps another plan of the patient"}},
)
def update_plan(
    patient_id: PatientId, plan_id: PlanId, body: PlanUpdate, db: DbSession, who: WritePrincipal
) -> PlanOut:
    """Change the given fields (e.g. an earlier ``end_date`` ends the plan early); the plan
    is checked whole and changes whole or not at all."""
    patient_or_404(db, patient_id, who)
    changes = body.model_dump(exclude_unset=True)
    if changes.get("paths") is not None:
        changes["paths"] = tuple(changes["paths"])
    plan = plans.update_plan(db, patient_id, plan_id, changes, actor=who.username)
    return PlanOut.model_validate(plan)


@router.get("/{plan_id}/adherence")
def read_adherence(
    patient_id: PatientId, plan_id: PlanId, db: DbSession, who: ReadPrincipal, day: Day = None
) -> AdherenceOut:
    """Prescribed against done, week by week, on the day (default today)."""
    patient_read(db, patient_id, who, "adherence_read")
    return AdherenceOut.of(plans.adherence(db, plans.plan_or_error(db, patient_id, plan_id), day))
