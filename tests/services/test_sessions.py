"""The services layer's session and pass rules, on a real (migrated) SQLite file."""

from __future__ import annotations

from datetime import date

import numpy as np
import pytest
from sqlalchemy import select

from myoreach.services import sessions as svc
from myoreach.services.sessions import SessionRuleError
from myoreach.storage import (
    AuditEntry,
    Consent,
    Patient,
    RobotSample,
    TrainingSession,
    Trial,
)
from myoreach.tasks import get_path


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        s.add(Patient(code="P-SVC"))
        s.commit()
        s.add(Consent(patient_id=1, given_on=date(2026, 1, 5), scopes=["treatment"]))
        s.commit()  # (not through the service: the tests count the audit entries)
    with migrated_factory() as s:
        yield s


def plan(db, **kw):  # type: ignore[no-untyped-def]
    args = {"patient_id": 1, "clinician_id": None, "mode": "open-loop", "path": "circle",
            "passes": 2, "actor": "dr_ada", **kw}  # fmt: skip
    return svc.plan_session(db, **args)


def circle(n: int = 481, seconds: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Once around the circle at constant speed: times (n,), positions (n, 2)."""
    path = get_path("circle")
    t = np.linspace(0.0, seconds, n)
    a = t / seconds * path.length
    xy = np.column_stack([np.interp(a, path.arc, path.points[:, 0]),
                          np.interp(a, path.arc, path.points[:, 1])])  # fmt: skip
    return t, xy


@pytest.mark.parametrize(
    ("kw", "kind", "message"),
    [
        ({"mode": "sideways"}, "invalid", "mode"),
        ({"path": "zigzag"}, "invalid", "path"),
        ({"passes": 0}, "invalid", "passes"),
        ({"passes": 21}, "invalid", "passes"),
        ({"patient_id": 99}, "not_found", "patient"),
    ],
)
def test_a_bad_plan_writes_nothing(db, kw, kind, message) -> None:
    with pytest.raises(SessionRuleError, match=message) as info:
        plan(db, **kw)
    assert info.value.kind == kind
    assert db.scalar(select(TrainingSession)) is None
    assert db.scalar(select(AuditEntry)) is None


def test_a_session_starts_once_and_ends_once_the_first_end_winning(db) -> None:
    s = plan(db)
    assert s.status == "planned" and s.planned_passes == 2
    assert svc.mark_running(db, s.id, actor="dr_ada", station={"station_id": "main"})
    assert not svc.mark_running(db, s.id, actor="api", station={"relay": "ws://x"})
    db.refresh(s)
    assert s.status == "running" and s.station == {"station_id": "main", "relay": "ws://x"}
    actions = [a for (a,) in db.execute(select(AuditEntry.action))]
    assert actions == ["session_create", "session_start"]  # started once, audited once
    assert svc.finish_session(db, s.id, "completed")
    assert not svc.finish_session(db, s.id, "stopped", reason="late stop")  # no second end
    db.refresh(s)
    assert (s.status, s.end_reason) == ("completed", "")
    with pytest.raises(SessionRuleError) as info:
        svc.mark_running(db, s.id, actor="x")
    assert info.value.kind == "conflict"
    with pytest.raises(SessionRuleError, match="status"):
        svc.finish_session(db, s.id, "exploded")


def test_a_pass_ends_once_with_its_true_status_and_the_services_metrics(db) -> None:
    s = plan(db)
    svc.mark_running(db, s.id, actor="dr_ada")
    svc.begin_pass(db, s.id, 0, "circle", 0.5)
    with pytest.raises(SessionRuleError, match="exists"):
        svc.begin_pass(db, s.id, 0, "circle", 0.5)
    t, xy = circle()
    out = svc.end_pass(db, s.id, 0, "completed", t_end=8.5, t=t + 0.5, xy=xy)
    # constant speed along the path itself: the paper's metrics are exactly 1 (Eq. 16-19)
    assert out.metrics is not None
    assert out.metrics["smoothness"] == pytest.approx(1.0, abs=1e-4)
    assert out.metrics["range_deviation"] == pytest.approx(1.0, abs=1e-3)
    assert out.metrics["normalized_path_length"] == pytest.approx(1.0, abs=5e-3)
    assert out.metrics["mean_speed"] == pytest.approx(get_path("circle").length / 8.0, rel=1e-3)
    with pytest.raises(SessionRuleError, match="already ended"):
        svc.end_pass(db, s.id, 0, "stopped", t_end=9.0, t=t, xy=xy)
    with pytest.raises(SessionRuleError, match="status"):
        svc.end_pass(db, s.id, 1, "done", t_end=9.0, t=t, xy=xy)
    trial = db.scalar(select(Trial).where(Trial.session_id == s.id))
    assert (trial.status, trial.t_start, trial.t_end) == ("completed", 0.5, 8.5)
    assert trial.metrics is not None and trial.metrics.smoothness == out.metrics["smoothness"]


def test_scoring_drops_times_that_do_not_increase_and_refuses_a_still_handle() -> None:
    t, xy = circle()
    clean = svc.score_pass(t, xy, get_path("circle"))
    # a restarted clock in the middle (the old bug: "times must be strictly increasing")
    bad_t = np.concatenate([t[:200], t[:50], t[200:]])
    bad_xy = np.concatenate([xy[:200], xy[:50], xy[200:]])
    assert svc.score_pass(bad_t, bad_xy, get_path("circle")) == clean
    still = np.repeat(xy[:1], 100, axis=0)
    assert svc.score_pass(t[:100], still, get_path("circle")) is None  # λs undefined
    assert svc.score_pass(t[:2], xy[:2], get_path("circle")) is None  # too short
    with pytest.raises(ValueError):
        svc.score_pass(t[:5], xy[:4], get_path("circle"))


def test_ending_a_session_with_a_pass_open_scores_it_from_the_stored_samples(db) -> None:
    s = plan(db)
    svc.mark_running(db, s.id, actor="dr_ada", station={"station_id": "main"})
    svc.begin_pass(db, s.id, 0, "circle", 1.0)
    t, xy = circle()
    for ti, (x, y) in zip(t[:240] + 1.0, xy[:240], strict=True):
        db.add(RobotSample(session_id=s.id, t=float(ti), x=float(x), y=float(y)))
    db.add(RobotSample(session_id=s.id, t=0.5, x=0.0, y=-0.525))  # before the pass: not its
    db.commit()
    other = plan(db)
    svc.mark_running(db, other.id, actor="dr_ada", station={"station_id": "elsewhere"})
    assert svc.close_abandoned(db, reason="crash", station_id="main") == [s.id]
    db.refresh(s)
    assert (s.status, s.end_reason) == ("interrupted", "crash")
    trial = db.scalar(select(Trial).where(Trial.session_id == s.id))
    assert trial.status == "interrupted" and trial.end_reason == "crash"
    assert trial.t_end == pytest.approx(t[239] + 1.0)
    assert trial.metrics is not None and trial.metrics.smoothness == pytest.approx(1.0, abs=1e-4)
    assert db.get(TrainingSession, other.id).status == "running"  # another station's
    assert svc.close_abandoned(db, reason="start-up") == [other.id]  # all of them


def test_session_notes_are_replaced_in_any_state_audited_and_bounded(db) -> None:
    s = plan(db)
    svc.mark_running(db, s.id, actor="dr_ada")
    svc.finish_session(db, s.id, "completed")
    noted = svc.set_session_notes(db, s.id, "  Tired after pass 2.\nShoulder pain 3/10.  ",
                                  actor="dr_bo")  # fmt: skip
    assert noted.notes == "Tired after pass 2.\nShoulder pain 3/10." and noted.status == "completed"
    for bad, kind in (("x" * 10_001, "invalid"), (None, "invalid")):
        with pytest.raises(SessionRuleError) as info:
            svc.set_session_notes(db, s.id, bad, actor="dr_bo")  # type: ignore[arg-type]
        assert info.value.kind == kind
    with pytest.raises(SessionRuleError) as info:
        svc.set_session_notes(db, 999, "x", actor="dr_bo")
    assert info.value.kind == "not_found"
    db.refresh(s)
    assert s.notes == "Tired after pass 2.\nShoulder pain 3/10."  # the refused ones changed nothing
    actions = db.scalars(select(AuditEntry.action).where(AuditEntry.actor == "dr_bo")).all()
    assert actions == ["session_notes"]


def test_a_sessions_assistance_is_stored_and_each_pass_keeps_its_own(db) -> None:
    from myoreach.tasks.assistance import PassAssistance

    s = plan(db, assistance={"adaptive": True, "guidance": 0.5})
    assert svc.session_assistance(s).adaptive and svc.session_assistance(s).guidance == 0.5
    paper = plan(db)
    assert paper.assistance is None and not svc.session_assistance(paper).adaptive
    svc.mark_running(db, s.id, actor="station")
    svc.begin_pass(db, s.id, 0, "circle", 0.0)
    svc.begin_pass(db, s.id, 1, "circle", 9.0, assistance=PassAssistance(0.35, 1.1),
                   note="error 0.0 mm <= 5 mm")  # fmt: skip
    with pytest.raises(SessionRuleError, match="guidance must be in"):
        svc.begin_pass(db, s.id, 2, "circle", 19.0, assistance=PassAssistance(1.5, 1.0))
    rows = db.scalars(select(Trial).where(Trial.session_id == s.id).order_by(Trial.index)).all()
    assert [(t.guidance, t.speed, t.assistance_note) for t in rows] == [
        (0.0, 1.0, ""), (0.35, 1.1, "error 0.0 mm <= 5 mm")]  # fmt: skip


@pytest.mark.parametrize(
    ("assistance", "message"),
    [
        ({"guidance": -0.5}, "assistance: guidance must be in [0, 1]"),
        ({"adaptive": True, "speed": 1.4, "speed_max": 1.2}, "outside [0.5, 1.2]"),
        ({"boost": 1}, "unknown assistance setting(s): boost"),
    ],
)
def test_a_bad_assistance_plans_no_session(db, assistance, message) -> None:
    with pytest.raises(SessionRuleError) as info:
        plan(db, assistance=assistance)
    assert info.value.kind == "invalid" and message in str(info.value)
    assert db.scalars(select(TrainingSession)).all() == []
    assert db.scalars(select(AuditEntry)).all() == []
