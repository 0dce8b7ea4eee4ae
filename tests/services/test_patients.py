"""The services layer's patient and score rules, on a real (migrated) SQLite file, and the
proof that the API and the dashboard follow the same ones."""

from __future__ import annotations

import math
from datetime import date

import pytest
from sqlalchemy import func, select

from myoreach.services import patients as svc
from myoreach.services.patients import PatientFields, PatientRuleError, ScoreFields
from myoreach.storage import AuditEntry, ClinicalScore, Patient
from myoreach.storage.people import PatientClinician, User
from myoreach_dashboard.records import PatientInput, PatientRecords, RecordError


def count(db, model) -> int:  # type: ignore[no-untyped-def]
    return int(db.scalar(select(func.count()).select_from(model)) or 0)


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        yield s


@pytest.mark.parametrize(
    ("code", "fields", "scores", "message"),
    [
        ("Anna Meier", None, (), "code"),  # a name: a space
        ("Zoë", None, (), "code"),  # a name: an accent
        ("", None, (), "code"),
        ("P" * 65, None, (), "code"),
        ("P-1", PatientFields(age=151), (), "age"),
        ("P-1", PatientFields(age=True), (), "age"),  # type: ignore[arg-type]
        ("P-1", PatientFields(sex="robot"), (), "sex"),
        ("P-1", PatientFields(affected_side="up"), (), "side"),
        ("P-1", PatientFields(height_cm=0.0), (), "height"),
        ("P-1", PatientFields(height_cm=math.nan), (), "height"),
        ("P-1", PatientFields(weight_kg=501.0), (), "weight"),
        ("P-1", PatientFields(diagnosis="x" * 256), (), "diagnosis"),
        ("P-1", None, (ScoreFields(" ", 3.0, date(2026, 1, 1)),), "instrument"),
        ("P-1", None, (ScoreFields("FMA-UE", math.inf, date(2026, 1, 1)),), "finite"),
        ("P-1", None, (ScoreFields("FMA-UE", 2e6, date(2026, 1, 1)),), "within"),
    ],
)
def test_a_bad_patient_writes_nothing(db, code, fields, scores, message) -> None:
    with pytest.raises(PatientRuleError, match=message) as info:
        svc.create_patient(db, code, fields, actor="dr_ada", scores=scores)
    assert info.value.kind == "invalid"
    assert count(db, Patient) == 0
    assert count(db, ClinicalScore) == 0
    assert count(db, AuditEntry) == 0


def test_a_patient_is_created_with_scores_audited_and_on_the_creators_team(db) -> None:
    user = User(username="dr_ada", password_hash="x", role="clinician")
    db.add(user)
    db.commit()
    p = svc.create_patient(
        db,
        "  P-001 ",
        PatientFields(age=61, height_cm=172, diagnosis=" stroke "),
        actor="dr_ada",
        creator_id=user.id,
        scores=[ScoreFields("FMA-UE", 38, date(2026, 1, 5))],
    )
    assert (p.code, p.age, p.height_cm, p.diagnosis) == ("P-001", 61, 172.0, "stroke")
    assert [(s.instrument, s.value) for s in p.scores] == [("FMA-UE", 38.0)]
    assert db.scalar(select(PatientClinician.user_id)) == user.id
    entry = db.scalars(select(AuditEntry)).one()
    assert (entry.actor, entry.action, entry.target) == (
        "dr_ada",
        "patient_create",
        f"patient/{p.id}",
    )


def test_a_taken_code_is_a_conflict_and_keeps_the_first(db) -> None:
    first = svc.create_patient(db, "P-1", PatientFields(age=40), actor="a")
    with pytest.raises(PatientRuleError, match="already exists") as info:
        svc.create_patient(db, "P-1", PatientFields(age=70), actor="b")
    assert info.value.kind == "conflict"
    assert [(p.id, p.age) for p in db.scalars(select(Patient))] == [(first.id, 40)]


def test_an_update_changes_only_the_given_fields_and_refuses_bad_ones_whole(db) -> None:
    p = svc.create_patient(db, "P-1", PatientFields(age=40, sex="female"), actor="a")
    svc.update_patient(db, p.id, {"age": 41, "notes": " walks with a cane "}, actor="dr_ada")
    db.expire_all()
    assert (p.age, p.sex, p.notes) == (41, "female", "walks with a cane")
    for bad, message in [
        ({"age": 42, "height_cm": -3.0}, "height"),  # the good half is not written either
        ({"code": "P-2"}, "cannot change code"),
        ({"sex": None}, "sex"),
    ]:
        with pytest.raises(PatientRuleError, match=message):
            svc.update_patient(db, p.id, bad, actor="dr_ada")
        db.expire_all()
        assert (p.code, p.age, p.height_cm, p.sex) == ("P-1", 41, None, "female")
    with pytest.raises(PatientRuleError) as info:
        svc.update_patient(db, 999, {"age": 1}, actor="dr_ada")
    assert info.value.kind == "not_found"
    actions = db.scalars(select(AuditEntry.action).order_by(AuditEntry.id)).all()
    assert actions == ["patient_create", "patient_update"]


def test_a_score_is_added_audited_and_a_bad_one_writes_nothing(db) -> None:
    p = svc.create_patient(db, "P-1", actor="a")
    svc.add_score(db, p.id, ScoreFields(" BBT ", 12, date(2026, 2, 1)), actor="dr_ada")
    with pytest.raises(PatientRuleError, match="finite"):
        svc.add_score(db, p.id, ScoreFields("BBT", math.nan, date(2026, 2, 2)), actor="dr_ada")
    with pytest.raises(PatientRuleError) as info:
        svc.add_score(db, 999, ScoreFields("BBT", 1.0, date(2026, 2, 2)), actor="dr_ada")
    assert info.value.kind == "not_found"
    assert [(s.instrument, s.value) for s in db.scalars(select(ClinicalScore))] == [("BBT", 12.0)]
    assert db.scalars(select(AuditEntry.action).order_by(AuditEntry.id)).all() == [
        "patient_create",
        "score_add",
    ]


def test_the_station_patient_is_registered_once(db) -> None:
    a = svc.station_patient(db, "VIRTUAL-1", "the virtual patient")
    b = svc.station_patient(db, "VIRTUAL-1", "ignored the second time")
    assert a.id == b.id and count(db, Patient) == 1 and a.notes == "the virtual patient"
    with pytest.raises(PatientRuleError):
        svc.station_patient(db, "not a code", "")


def test_the_dashboard_refuses_a_name(migrated_factory) -> None:
    """The dashboard's form once took any 1–64 characters, so a real name went in; it now
    answers with the service's message (the API's schema uses the same pattern)."""
    records = PatientRecords(migrated_factory)
    with pytest.raises(RecordError, match="never a name"):
        records.create_patient(PatientInput(code="Anna Meier"))
    with pytest.raises(RecordError, match="already exists"):
        records.create_patient(PatientInput(code="P-7"))
        records.create_patient(PatientInput(code="P-7"))
    with migrated_factory() as s:
        assert [p.code for p in s.scalars(select(Patient))] == ["P-7"]


def test_a_known_instruments_score_stays_in_its_range(db) -> None:
    p = svc.create_patient(db, "P-1", actor="a")
    for instrument, bad in [("FMA-UE", 67.0), ("ARAT", -1.0), ("MAS", 5.0)]:
        with pytest.raises(PatientRuleError, match=f"a {instrument} score is"):
            svc.add_score(db, p.id, ScoreFields(instrument, bad, date(2026, 2, 1)), actor="a")
    svc.add_score(db, p.id, ScoreFields("MAS", 1.5, date(2026, 2, 1)), actor="a")  # "1+"
    svc.add_score(db, p.id, ScoreFields("MoCA", 26, date(2026, 2, 1)), actor="a")  # any other
    assert [s.instrument for s in db.scalars(select(ClinicalScore))] == ["MAS", "MoCA"]


def test_the_dashboard_writes_notes_and_scores_for_its_care_team_only(migrated_factory) -> None:
    from myoreach_dashboard.records import Viewer

    with migrated_factory() as s:
        user = User(username="dr_ada", password_hash="x", role="clinician")
        s.add(user)
        s.commit()
        uid = user.id
    records = PatientRecords(migrated_factory)
    mine = records.create_patient(PatientInput(code="P-MINE"), "dr_ada", creator_id=uid).id
    other = records.create_patient(PatientInput(code="P-OTHER")).id
    ada = Viewer(uid, "dr_ada", "clinician")
    records.set_notes(mine, "  Walks with a cane. ", "dr_ada", ada)
    records.add_score(mine, "FMA-UE", 38, date(2026, 2, 1), "dr_ada", ada)
    for write in (
        lambda: records.set_notes(other, "x", "dr_ada", ada),
        lambda: records.add_score(other, "FMA-UE", 30, date(2026, 2, 1), "dr_ada", ada),
    ):
        with pytest.raises(RecordError, match="no patient"):
            write()
    with pytest.raises(RecordError, match="FMA-UE score is 0 to 66"):
        records.add_score(mine, "FMA-UE", 70, date(2026, 2, 1), "dr_ada", ada)
    detail = records.detail(mine)
    assert detail.notes == "Walks with a cane." and [s.value for s in detail.scores] == [38.0]
    assert records.detail(other).notes == "" and records.detail(other).scores == ()
    with migrated_factory() as s:
        updates = s.scalars(select(AuditEntry).where(AuditEntry.action == "patient_update"))
        assert [(e.actor, e.target, e.detail) for e in updates] == [
            ("dr_ada", f"patient/{mine}", {"fields": ["notes"]})
        ]


def test_an_archived_patient_keeps_its_records_and_gets_no_new_session_or_plan(
    db, migrated_factory
) -> None:
    from datetime import timedelta

    from myoreach.services import plans, sessions
    from myoreach.services.consents import ConsentFields
    from myoreach.storage import TrainingSession

    p = svc.create_patient(db, "P-ARCH", actor="dr_ada", consent=ConsentFields(date(2026, 1, 5)))
    s = sessions.plan_session(db, patient_id=p.id, clinician_id=None, mode="open-loop",
                              path="circle", actor="dr_ada")  # fmt: skip
    # a session not yet ended holds the archive back
    with pytest.raises(PatientRuleError, match=f"session {s.id} .* has not ended") as info:
        svc.archive_patient(db, p.id, actor="dr_ada")
    assert info.value.kind == "conflict" and db.get(Patient, p.id).archived_at is None
    sessions.finish_session(db, s.id, "stopped", reason="test")
    archived = svc.archive_patient(db, p.id, actor="dr_bo")
    assert archived.archived_at is not None and archived.archived_by == "dr_bo"
    with pytest.raises(PatientRuleError, match="already archived"):
        svc.archive_patient(db, p.id, actor="dr_bo")
    today = plans.utc_today()
    for make in (
        lambda: sessions.plan_session(db, patient_id=p.id, clinician_id=None, mode="open-loop",
                                      path="circle", actor="dr_ada"),
        lambda: plans.prescribe(db, p.id, plans.PlanFields("open-loop", ("circle",), 3, 1, today,
                                today + timedelta(days=6)), actor="dr_ada"),
    ):  # fmt: skip
        with pytest.raises(PatientRuleError, match="is archived: restore it") as info:
            make()
        assert info.value.kind == "conflict"
    assert count(db, TrainingSession) == 1  # its session is kept, no new one
    # the dashboard lists it only when asked
    records = PatientRecords(migrated_factory)
    assert [x.code for x in records.list_patients()] == []
    assert [x.code for x in records.list_patients(include_archived=True)] == ["P-ARCH"]
    restored = svc.restore_patient(db, p.id, actor="dr_ada")
    assert restored.archived_at is None and restored.archived_by == ""
    with pytest.raises(PatientRuleError, match="not archived"):
        svc.restore_patient(db, p.id, actor="dr_ada")
    assert sessions.plan_session(db, patient_id=p.id, clinician_id=None, mode="open-loop",
                                 path="circle", actor="dr_ada").id != s.id  # fmt: skip
    actions = db.scalars(select(AuditEntry.action).where(AuditEntry.action.like("patient_%")))
    assert list(actions) == ["patient_create", "patient_archive", "patient_restore"]
