"""Patients' consents on a real (migrated) SQLite file: a session needs a treatment consent
in force, bad consents write nothing, a withdrawal keeps the record."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy import func, select

from myoreach.services import consents as svc
from myoreach.services.consents import ConsentFields, ConsentRuleError
from myoreach.services.patients import create_patient, station_patient
from myoreach.services.sessions import plan_session
from myoreach.storage import AuditEntry, Consent, Patient, TrainingSession

TODAY = svc._today()


def count(db, model) -> int:  # type: ignore[no-untyped-def]
    return int(db.scalar(select(func.count()).select_from(model)) or 0)


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        yield s


def session_for(db, patient_id: int) -> TrainingSession:  # type: ignore[no-untyped-def]
    return plan_session(
        db,
        patient_id=patient_id,
        clinician_id=None,
        mode="open-loop",
        path="circle",
        actor="dr_ada",
    )


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        (ConsentFields(TODAY + timedelta(days=1)), "in the future"),
        (ConsentFields(TODAY, ()), "covers one or more"),
        (ConsentFields(TODAY, ("treatment", "marketing")), "unknown scope 'marketing'"),
        (ConsentFields(TODAY, note="x" * 1001), "note"),
        (ConsentFields("2026-01-01"), "given_on must be a date"),  # type: ignore[arg-type]
    ],
)
def test_a_bad_consent_writes_nothing_not_even_the_patient(db, fields, message) -> None:
    p = Patient(code="P-C0")
    db.add(p)
    db.commit()
    with pytest.raises(ConsentRuleError, match=message) as info:
        svc.record_consent(db, p.id, fields, actor="dr_ada")
    assert info.value.kind == "invalid"
    # registered with a bad consent: neither the patient nor the consent is stored
    with pytest.raises(ConsentRuleError, match=message):
        create_patient(db, "P-C1", actor="dr_ada", consent=fields)
    assert count(db, Consent) == 0 and count(db, Patient) == 1 and count(db, AuditEntry) == 0


def test_no_session_without_a_treatment_consent_in_force(db) -> None:
    p = create_patient(db, "P-C2", actor="dr_ada")
    with pytest.raises(ConsentRuleError, match="no treatment consent on record") as info:
        session_for(db, p.id)
    assert info.value.kind == "conflict" and count(db, TrainingSession) == 0
    # a research-only consent does not cover treatment
    research = svc.record_consent(db, p.id, ConsentFields(TODAY, ("research",)), actor="dr_ada")
    with pytest.raises(ConsentRuleError):
        session_for(db, p.id)
    c = svc.record_consent(
        db,
        p.id,
        ConsentFields(TODAY - timedelta(days=3), ("data_export", "treatment"), " form in file 12 "),
        actor="dr_bo",
    )
    assert (c.scopes, c.note, c.recorded_by) == (
        ["treatment", "data_export"],
        "form in file 12",
        "dr_bo",
    )
    assert session_for(db, p.id).patient_id == p.id
    assert svc.in_force(db, p.id, "treatment") is c
    assert svc.in_force(db, p.id, "treatment", TODAY - timedelta(days=4)) is None  # before it

    # withdrawn today: the record stays, no new session
    withdrawn = svc.withdraw_consent(db, p.id, c.id, actor="dr_ada")
    assert withdrawn.withdrawn_on == TODAY and withdrawn.withdrawn_by == "dr_ada"
    with pytest.raises(ConsentRuleError, match="no treatment consent"):
        session_for(db, p.id)
    assert svc.in_force(db, p.id, "treatment", TODAY - timedelta(days=1)) is c  # it was
    assert [x.id for x in svc.consents_of(db, p.id)] == [research.id, c.id]  # latest given first
    for bad, kind in (
        (lambda: svc.withdraw_consent(db, p.id, c.id, actor="x"), "conflict"),
        (lambda: svc.withdraw_consent(db, p.id, 9999, actor="x"), "not_found"),
        (lambda: svc.withdraw_consent(db, p.id + 1, c.id, actor="x"), "not_found"),
    ):
        with pytest.raises(ConsentRuleError) as info:
            bad()
        assert info.value.kind == kind
    with pytest.raises(ConsentRuleError, match="between"):  # before it was given
        svc.withdraw_consent(db, p.id, research.id, on=TODAY - timedelta(days=9), actor="x")
    actions = db.scalars(select(AuditEntry.action).where(AuditEntry.action.like("consent_%")))
    assert list(actions) == ["consent_record", "consent_record", "consent_withdraw"]


def test_the_stations_virtual_patient_has_its_consent_recorded_once(db) -> None:
    vp = station_patient(db, "VIRTUAL-1", "the virtual patient")
    again = station_patient(db, "VIRTUAL-1", "the virtual patient")
    assert again.id == vp.id
    (c,) = svc.consents_of(db, vp.id)
    assert c.recorded_by == "station" and "simulated" in c.note
    assert c.scopes == ["treatment", "data_export", "research"]  # its exports follow the rule
    assert session_for(db, vp.id).patient_id == vp.id
    # a station of an earlier version recorded the treatment scope only: the rest is added
    old = station_patient(db, "VIRTUAL-1-S4", "the virtual patient")
    for c in svc.consents_of(db, old.id):
        svc.withdraw_consent(db, old.id, c.id, actor="test")
    svc.record_consent(db, old.id, svc.ConsentFields(TODAY, ("treatment",)), actor="station")
    station_patient(db, "VIRTUAL-1-S4", "the virtual patient")
    assert svc.in_force(db, old.id, "data_export") is not None
