"""Treatment plans, the day's prescription and adherence, on a real (migrated) SQLite file.

The adherence figures are counted by hand from the plan's calendar below (a week is 7 days
from the plan's start; the last, shorter week's dose is rounded from the weekly dose)."""

from __future__ import annotations

from datetime import UTC, date, datetime, timedelta

import pytest
from sqlalchemy import func, select

from myoreach.services import plans as svc
from myoreach.services.plans import PlanFields, PlanRuleError
from myoreach.services.sessions import plan_session
from myoreach.storage import AuditEntry, Consent, Patient, TrainingSession, TreatmentPlan, Trial

START = date(2026, 11, 2)  # a Monday
END = date(2026, 11, 24)  # 23 days: weeks of 7, 7, 7 and 2 days


def count(db, model) -> int:  # type: ignore[no-untyped-def]
    return int(db.scalar(select(func.count()).select_from(model)) or 0)


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        yield s


@pytest.fixture
def patient(db) -> Patient:
    p = Patient(code="P-PLAN")
    db.add(p)
    db.commit()
    db.add(Consent(patient_id=p.id, given_on=date(2026, 1, 5), scopes=["treatment"]))
    db.commit()  # (not through the service: the tests count the audit entries)
    return p


def fields(**changes) -> PlanFields:  # type: ignore[no-untyped-def]
    base = PlanFields(
        mode="closed-loop",
        paths=("circle", "sine1"),
        sessions_per_week=3,
        passes_per_session=2,
        start_date=START,
        end_date=END,
        goal=" reach ",
    )
    return PlanFields(**{**base.__dict__, **changes})


def given(db, patient: Patient, plan_id: int | None, day: date, status: str, passes: list[str]):  # type: ignore[no-untyped-def]
    """A past session of the patient on ``day`` with passes of the given statuses."""
    at = datetime(day.year, day.month, day.day, 10, tzinfo=UTC)
    s = TrainingSession(
        patient_id=patient.id,
        mode="closed-loop",
        path="circle",
        status=status,
        plan_id=plan_id,
        created_at=at,
        started_at=at,
    )
    db.add(s)
    db.flush()
    for i, st in enumerate(passes):
        db.add(Trial(session_id=s.id, index=i, path="circle", status=st))
    db.commit()
    return s


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"mode": "sideways"}, "mode"),
        ({"paths": ()}, "at least one"),
        ({"paths": ("circle", "zigzag")}, "unknown path 'zigzag'"),
        ({"paths": ("circle", "circle")}, "once"),
        ({"sessions_per_week": 0}, "sessions_per_week"),
        ({"sessions_per_week": 15}, "sessions_per_week"),
        ({"sessions_per_week": True}, "sessions_per_week"),
        ({"passes_per_session": 21}, "passes_per_session"),
        ({"passes_per_session": 2.5}, "passes_per_session"),
        ({"end_date": START - timedelta(days=1)}, "before its start"),
        ({"end_date": START + timedelta(days=366)}, "366 days"),
        ({"start_date": datetime(2026, 11, 2, tzinfo=UTC)}, "start_date must be a date"),
        ({"goal": "x" * 2001}, "goal"),
        ({"assistance": {"guidance": 2.0}}, r"assistance: guidance must be in \[0, 1\]"),
        ({"assistance": {"speed_min": 1.4, "speed_max": 0.6}}, "speed_min"),
        ({"assistance": "adaptive"}, "assistance: assistance must be an object"),
    ],
)
def test_a_bad_plan_writes_nothing(db, patient, changes, message) -> None:
    with pytest.raises(PlanRuleError, match=message) as info:
        svc.prescribe(db, patient.id, fields(**changes), actor="dr_ada")
    assert info.value.kind == "invalid"
    assert count(db, TreatmentPlan) == 0 and count(db, AuditEntry) == 0


def test_a_plan_is_stored_audited_and_plans_never_overlap(db, patient) -> None:
    plan = svc.prescribe(db, patient.id, fields(), actor="dr_ada")
    assert (plan.paths, plan.goal, plan.prescribed_by) == (["circle", "sine1"], "reach", "dr_ada")
    audit = db.scalars(select(AuditEntry)).all()
    assert [(a.actor, a.action, a.target) for a in audit] == [
        ("dr_ada", "plan_create", f"patient/{patient.id}/plan/{plan.id}")
    ]
    # one day in common with the first plan: refused
    with pytest.raises(PlanRuleError, match=f"plan {plan.id} runs") as info:
        svc.prescribe(
            db, patient.id, fields(start_date=END, end_date=END + timedelta(days=9)), actor="dr_ada"
        )
    assert info.value.kind == "conflict"
    after = svc.prescribe(
        db,
        patient.id,
        fields(start_date=END + timedelta(days=1), end_date=END + timedelta(days=9)),
        actor="dr_ada",
    )
    assert [p.id for p in svc.plans_of(db, patient.id)] == [after.id, plan.id]
    assert svc.plan_on(db, patient.id, END) is plan
    assert svc.plan_on(db, patient.id, END + timedelta(days=1)) is after
    assert svc.plan_on(db, patient.id, START - timedelta(days=1)) is None
    with pytest.raises(PlanRuleError) as info:
        svc.prescribe(
            db, 9999, fields(start_date=date(2030, 1, 1), end_date=date(2030, 1, 2)), actor="dr_ada"
        )
    assert info.value.kind == "not_found"


def test_a_plan_is_changed_whole_or_not_at_all(db, patient) -> None:
    plan = svc.prescribe(db, patient.id, fields(), actor="dr_ada")
    nxt = svc.prescribe(
        db,
        patient.id,
        fields(start_date=END + timedelta(days=1), end_date=END + timedelta(days=20)),
        actor="dr_ada",
    )
    for changes, kind in (
        ({"end_date": END + timedelta(days=1)}, "conflict"),  # into the next plan
        ({"sessions_per_week": 5, "paths": ()}, "invalid"),  # one bad field: none changes
        ({"patient_id": 2}, "invalid"),  # not a plan field
    ):
        with pytest.raises(PlanRuleError) as info:
            svc.update_plan(db, patient.id, plan.id, changes, actor="dr_ada")
        assert info.value.kind == kind
        db.refresh(plan)
        assert (plan.sessions_per_week, plan.end_date, plan.paths) == (3, END, ["circle", "sine1"])
    with pytest.raises(PlanRuleError) as info:
        svc.update_plan(db, patient.id + 1, plan.id, {"goal": "x"}, actor="dr_ada")
    assert info.value.kind == "not_found"
    ended = svc.update_plan(
        db,
        patient.id,
        plan.id,
        {"end_date": START + timedelta(days=9), "sessions_per_week": 4},
        actor="dr_bo",
    )
    assert (ended.end_date, ended.sessions_per_week, ended.mode) == (
        date(2026, 11, 11),
        4,
        "closed-loop",
    )
    assert nxt.start_date == END + timedelta(days=1)
    actions = db.scalars(select(AuditEntry.action).order_by(AuditEntry.id)).all()
    assert actions == ["plan_create", "plan_create", "plan_update"]


def test_week_dose_rounds_the_weekly_dose_to_the_weeks_days() -> None:
    # 3 a week over 2 days: 0.86 -> 1; 5 over 3 days: 2.14 -> 2; 7 over 1: 1; 1 over 1: 0.14 -> 1
    assert [
        svc.week_dose(3, 7),
        svc.week_dose(3, 2),
        svc.week_dose(5, 3),
        svc.week_dose(7, 1),
        svc.week_dose(1, 1),
        svc.week_dose(14, 4),
    ] == [3, 1, 2, 1, 1, 8]


def test_adherence_counts_the_sessions_that_took_place_week_by_week(db, patient) -> None:
    plan = svc.prescribe(db, patient.id, fields(), actor="dr_ada")
    done2 = ["completed", "completed"]
    # week 0 (11-02..11-08): four sessions took place (one more than the dose), 7 passes
    for day, passes in ((2, done2), (4, done2), (6, ["completed", "stopped"]), (8, done2)):
        given(db, patient, plan.id, date(2026, 11, day), "completed", passes)
    # week 1 (11-09..11-15): one took place (stopped after a completed pass); one stopped
    # before any pass was completed, one never started, one outside the plan: none counts
    given(db, patient, plan.id, date(2026, 11, 10), "stopped", ["completed", "stopped"])
    given(db, patient, plan.id, date(2026, 11, 11), "stopped", ["stopped"])
    given(db, patient, plan.id, date(2026, 11, 12), "planned", [])
    given(db, patient, None, date(2026, 11, 13), "completed", done2)
    # week 2 (11-16..11-22), the current one on 11-18: one so far
    given(db, patient, plan.id, date(2026, 11, 17), "completed", done2)

    a = svc.adherence(db, plan, date(2026, 11, 18))
    got = [
        (
            w.start.day,
            w.end.day,
            w.sessions_planned,
            w.sessions_done,
            w.passes_planned,
            w.passes_done,
            w.state,
        )
        for w in a.weeks
    ]
    assert got == [
        (2, 8, 3, 4, 6, 7, "ended"),
        (9, 15, 3, 1, 6, 1, "ended"),
        (16, 22, 3, 1, 6, 2, "current"),
        (23, 24, 1, 0, 2, 0, "coming"),
    ]
    # the ended weeks: min(4, 3) + 1 of 3 + 3 sessions; min(7, 6) + 1 of 12 passes
    assert (a.sessions_done_to_date, a.sessions_planned_to_date) == (4, 6)
    assert (a.passes_done_to_date, a.passes_planned_to_date) == (7, 12)
    assert a.ratio == pytest.approx(4 / 6)
    assert a.current is not None and a.current.index == 2
    # before the first week ends there is no ratio yet; after the plan, every week counts
    early = svc.adherence(db, plan, date(2026, 11, 3))
    assert early.ratio is None and early.current is not None and early.current.index == 0
    late = svc.adherence(db, plan, date(2026, 12, 1))
    assert late.current is None and late.sessions_planned_to_date == 10
    assert late.sessions_done_to_date == 3 + 1 + 1

    # the day's prescription: six sessions took place, so the paths' turn is back at circle
    rx = svc.prescription(db, patient.id, date(2026, 11, 18))
    assert rx is not None
    assert (rx.plan_id, rx.mode, rx.path, rx.passes) == (plan.id, "closed-loop", "circle", 2)
    assert (rx.week_index, rx.sessions_done_this_week, rx.sessions_planned_this_week) == (2, 1, 3)
    assert rx.sessions_done_today == 0 and not rx.week_dose_met
    given(db, patient, plan.id, date(2026, 11, 18), "completed", done2)
    rx = svc.prescription(db, patient.id, date(2026, 11, 18))
    assert rx is not None and rx.path == "sine1" and rx.sessions_done_today == 1
    assert svc.prescription(db, patient.id, date(2026, 11, 25)) is None


def test_a_session_under_a_plan_must_fit_it(db, patient) -> None:
    today = svc.utc_today()
    plan = svc.prescribe(db, patient.id, fields(start_date=today, end_date=today), actor="dr_ada")
    other = Patient(code="P-OTHER")
    db.add(other)
    db.commit()
    db.add(Consent(patient_id=other.id, given_on=date(2026, 1, 5), scopes=["treatment"]))
    db.commit()
    for patient_id, mode, path, message in (
        (patient.id, "open-loop", "circle", "prescribes closed-loop"),
        (patient.id, "closed-loop", "co-ptp", "prescribes circle, sine1"),
        (other.id, "closed-loop", "circle", "has no plan"),
    ):
        with pytest.raises(PlanRuleError, match=message):
            plan_session(
                db,
                patient_id=patient_id,
                clinician_id=None,
                mode=mode,
                path=path,
                passes=2,
                plan_id=plan.id,
                actor="dr_ada",
            )
    assert count(db, TrainingSession) == 0
    s = plan_session(
        db,
        patient_id=patient.id,
        clinician_id=None,
        mode="closed-loop",
        path="sine1",
        passes=1,
        plan_id=plan.id,
        actor="dr_ada",
    )
    assert s.plan_id == plan.id
    svc.update_plan(
        db,
        patient.id,
        plan.id,
        {"start_date": today - timedelta(days=3), "end_date": today - timedelta(days=1)},
        actor="dr_ada",
    )
    with pytest.raises(PlanRuleError, match="runs from"):
        plan_session(
            db,
            patient_id=patient.id,
            clinician_id=None,
            mode="closed-loop",
            path="circle",
            passes=1,
            plan_id=plan.id,
            actor="dr_ada",
        )


def test_a_plans_assistance_goes_to_its_sessions(db, patient) -> None:
    aan = {"adaptive": True, "guidance": 0.6, "guidance_min": 0.2, "speed_max": 1.3}
    today = svc.utc_today()
    plan = svc.prescribe(db, patient.id, fields(start_date=today - timedelta(days=1),
                                                end_date=today + timedelta(days=20),
                                                assistance=aan), actor="dr_ada")  # fmt: skip
    stored = dict(plan.assistance or {})
    assert stored["adaptive"] and stored["guidance"] == 0.6 and stored["speed_max"] == 1.3
    assert stored["target_error_mm"] == 5.0  # the defaults are stored too
    rx = svc.prescription(db, patient.id)
    assert rx is not None and rx.assistance == stored
    s = plan_session(db, patient_id=patient.id, clinician_id=None, mode="closed-loop",
                     path="circle", plan_id=plan.id, actor="dr_ada")  # fmt: skip
    assert s.assistance == stored  # the plan's, since the session names none
    own = plan_session(db, patient_id=patient.id, clinician_id=None, mode="closed-loop",
                       path="circle", plan_id=plan.id, assistance={"guidance": 0.1},
                       actor="dr_ada")  # fmt: skip
    assert own.assistance is not None and own.assistance["guidance"] == 0.1
    assert not own.assistance["adaptive"]
    svc.update_plan(db, patient.id, plan.id, {"assistance": None}, actor="dr_ada")
    assert svc.plan_or_error(db, patient.id, plan.id).assistance is None  # the paper's again
