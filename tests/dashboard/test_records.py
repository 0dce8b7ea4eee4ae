"""Patients, scores, sessions and trial metrics through the real storage models (SQLite)."""

from __future__ import annotations

import json
from datetime import date

import numpy as np
import pytest

from myoreach.services.export.csv_export import csv_header
from myoreach.services.sessions import score_pass
from myoreach.storage import AuditEntry, Patient, RobotSample, TrainingSession
from myoreach.tasks import get_path
from myoreach_dashboard.records import PatientInput, PatientRecords, RecordError, RobotSampleRow

from .conftest import CONSENT


def _circle_pass() -> tuple[np.ndarray, np.ndarray]:
    """A handle that goes once around the circle in 8 s, at 60 Hz: times (n,), xy (n, 2)."""
    path = get_path("circle")
    t = np.arange(0.0, 8.0, 1 / 60)
    a = t / 8.0 * path.length
    xy = np.column_stack([np.interp(a, path.arc, path.points[:, 0]),
                          np.interp(a, path.arc, path.points[:, 1])])  # fmt: skip
    return t, xy


T, XY = _circle_pass()
METRICS = score_pass(T, XY, get_path("circle"))
assert METRICS is not None


def _stored_pass(r: PatientRecords, sid: int, index: int, status: str, moved: bool) -> None:
    r.begin_pass(sid, index, "circle", float(index) * 10.0)
    if moved:
        r.end_pass(sid, index, status, 8.0, "", T, XY)
    else:  # the handle never moved: nothing can be scored
        r.end_pass(sid, index, status, 1.0, "timeout", T[:60], np.repeat(XY[:1], 60, axis=0))


def test_create_list_search(session_factory) -> None:
    r = PatientRecords(session_factory)
    r.create_patient(PatientInput(code=" P-002 ", age=61, sex="male", diagnosis="stroke, left"))
    r.create_patient(PatientInput(code="P-001", affected_side="right", diagnosis="TBI"))
    assert [p.code for p in r.list_patients()] == ["P-001", "P-002"]
    assert [p.code for p in r.list_patients("stroke")] == ["P-002"]
    assert [p.code for p in r.list_patients("p-00")] == ["P-001", "P-002"]
    assert r.list_patients("zzz") == []


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (PatientInput(code="  "), "code"),
        (PatientInput(code="X", age=200), "age"),
        (PatientInput(code="X", sex="robot"), "sex"),
        (PatientInput(code="X", affected_side="up"), "side"),
        (PatientInput(code="X", height_cm=-1.0), "height"),
    ],
)
def test_invalid_patient_is_refused_and_nothing_written(session_factory, bad, message) -> None:
    r = PatientRecords(session_factory)
    with pytest.raises(RecordError, match=message):
        r.create_patient(bad)
    with session_factory() as db:
        assert db.query(Patient).count() == 0


def test_duplicate_code_is_refused(session_factory) -> None:
    r = PatientRecords(session_factory)
    r.create_patient(PatientInput(code="P-1"))
    with pytest.raises(RecordError, match="already exists"):
        r.create_patient(PatientInput(code="P-1"))
    assert len(r.list_patients()) == 1


def test_detail_scores_sessions_and_metrics_round_trip(session_factory) -> None:
    r = PatientRecords(session_factory)
    pid = r.create_patient(PatientInput(code="P-9", age=50, height_cm=172.0), consent=CONSENT).id
    r.add_score(pid, "FMA-UE", 38.0, date(2026, 1, 5))
    sid = r.start_session(pid, None, "open-loop", "circle", passes=2)
    _stored_pass(r, sid, 0, "completed", moved=True)
    _stored_pass(r, sid, 1, "stopped", moved=False)
    r.finish_session(sid, "completed")
    d = r.detail(pid)
    assert d.patient.code == "P-9" and d.patient.n_sessions == 1 and d.height_cm == 172.0
    assert [(s.instrument, s.value) for s in d.scores] == [("FMA-UE", 38.0)]
    assert [(t.index, t.status) for t in d.trials] == [(0, "completed"), (1, "stopped")]
    assert d.trials[0].metrics == {k: METRICS[k] for k in d.trials[0].metrics}
    assert set(d.trials[0].metrics) == {
        "smoothness",
        "range_deviation",
        "normalized_path_length",
        "sparc",
    }
    assert d.trials[1].metrics == {}
    with session_factory() as db:
        s = db.get(TrainingSession, sid)
        assert s is not None and s.status == "completed" and s.ended_at is not None
        ran = (s.ended_at - s.started_at).total_seconds() if s.started_at else None
    (row,) = d.sessions  # one pass of two completed; it ran from its start to its end
    assert (row.session_id, row.status, row.passes_done, row.passes_planned) == (
        sid, "completed", 1, 2
    )  # fmt: skip
    assert ran is not None and row.duration_s == pytest.approx(ran) and row.plan_id is None
    r.set_session_notes(sid, "Tired.", "dr_ada")
    assert r.detail(pid).sessions[0].notes == "Tired."
    assert r.list_patients()[0].n_sessions == 1


def test_unknown_ids_raise(session_factory) -> None:
    r = PatientRecords(session_factory)
    with pytest.raises(RecordError):
        r.detail(12345)
    with pytest.raises(RecordError):
        r.start_session(12345, None, "open-loop", "circle")
    with pytest.raises(RecordError):
        r.finish_session(999, "completed")


def _session_with_samples(r: PatientRecords) -> tuple[int, int]:
    pid = r.create_patient(PatientInput(code="P-X"), consent=CONSENT, actor="dr_ada").id
    sid = r.start_session(pid, None, "closed-loop", "sine1", actor="dr_ada")
    r.add_robot_samples(
        sid,
        [
            RobotSampleRow(t=0.1 * k, x=0.01 * k, y=-0.5, intent=3, safety_state="ok")
            for k in range(5)
        ],
    )
    r.begin_pass(sid, 0, "sine1", 0.0)
    r.end_pass(sid, 0, "interrupted", 0.4, "emergency stop", None, None)  # the stored samples
    r.finish_session(sid, "emergency_stopped", actor="dr_ada")
    return pid, sid


def test_samples_are_stored_and_exported_in_the_api_formats(session_factory) -> None:
    r = PatientRecords(session_factory)
    _, sid = _session_with_samples(r)
    with session_factory() as db:
        rows = db.query(RobotSample).filter_by(session_id=sid).order_by(RobotSample.t).all()
    assert [(s.x, s.intent) for s in rows] == [(0.01 * k, 3) for k in range(5)]
    doc = json.loads(r.export_session(sid, "json", "dr_ada"))
    assert doc["session"]["id"] == sid and doc["session"]["mode"] == "closed-loop"
    assert doc["trials"][0]["status"] == "interrupted"
    assert doc["trials"][0]["metrics"]["smoothness"] == pytest.approx(1 / 1.0, rel=0.2)
    text = r.export_session(sid, "csv", "dr_ada").decode()
    assert text.splitlines()[0].split(",") == csv_header()
    assert len(text.splitlines()) > 5
    with pytest.raises(RecordError, match="format"):
        r.export_session(sid, "xml", "dr_ada")  # type: ignore[arg-type]
    with pytest.raises(RecordError, match="no session"):
        r.export_session(sid + 1, "csv", "dr_ada")


def test_an_export_needs_the_patients_data_export_consent(session_factory) -> None:
    from myoreach.services.consents import ConsentFields

    r = PatientRecords(session_factory)
    pid = r.create_patient(PatientInput(code="P-NOEXP"), consent=ConsentFields(date(2026, 1, 5)),
                           actor="dr_ada").id  # fmt: skip
    sid = r.start_session(pid, None, "open-loop", "circle", actor="dr_ada")
    r.finish_session(sid, "stopped", actor="dr_ada")
    for fmt in ("csv", "json", "edf"):
        with pytest.raises(RecordError, match="no data export consent"):
            r.export_session(sid, fmt, "dr_ada")  # type: ignore[arg-type]
    with session_factory() as db:
        actions = [e.action for e in db.query(AuditEntry).filter_by(target=f"session/{sid}")]
    assert actions.count("export_refused") == 3 and "export" not in actions


def test_actions_are_audited_like_the_api(session_factory) -> None:
    r = PatientRecords(session_factory)
    pid, sid = _session_with_samples(r)
    r.export_session(sid, "csv", "dr_ada")
    with session_factory() as db:
        log = [(e.actor, e.action, e.target) for e in db.query(AuditEntry).order_by(AuditEntry.id)]
    assert log == [
        ("dr_ada", "patient_create", f"patient/{pid}"),
        ("dr_ada", "consent_record", f"patient/{pid}/consent/1"),  # given at registration
        ("dr_ada", "session_create", f"session/{sid}"),
        ("dr_ada", "session_start", f"session/{sid}"),
        ("dr_ada", "session_emergency_stop", f"session/{sid}"),
        ("dr_ada", "export", f"session/{sid}"),
    ]


def test_progress_is_the_apis_and_counts_completed_passes_only(session_factory) -> None:
    r = PatientRecords(session_factory)
    pid, _ = _session_with_samples(r)  # its only pass was interrupted: not in the progress
    assert r.progress(pid).series == []
    sid = r.start_session(pid, None, "open-loop", "circle", passes=3)
    _stored_pass(r, sid, 0, "completed", moved=True)
    r.begin_pass(sid, 1, "circle", 10.0)
    r.end_pass(sid, 1, "stopped", 12.0, "stopped by dr_ada", T[:120], XY[:120])
    r.finish_session(sid, "stopped")
    p = r.progress(pid)
    assert [(s.path, s.mode) for s in p.series] == [("circle", "open-loop")]
    point = p.series[0].points[0]
    assert point.n_trials == 1 and point.smoothness == METRICS["smoothness"]
    newest, label = r.session_choices(pid)[0]  # newest first, named by date and path
    assert newest == point.session_id
    assert label.startswith(f"#{newest} · ") and "Circle, open-loop · stopped" in label
    with pytest.raises(RecordError):
        r.progress(pid + 100)


def test_protocol_recording_is_saved_and_registered(session_factory, tmp_path) -> None:
    import numpy as np

    from myoreach.recording import Recording, load_recording
    from myoreach.storage import RecordingRow

    r = PatientRecords(session_factory)
    pid = r.create_patient(PatientInput(code="P-R"), consent=CONSENT).id
    rec = Recording(
        emg=np.ones((100, 11), np.float32),
        label=np.zeros(100, np.int8),
        region="L",
        force_level=5.0,
    )
    path = r.save_protocol_recording(pid, rec, tmp_path)
    back = load_recording(path)
    np.testing.assert_array_equal(back.emg, rec.emg)
    assert (back.region, back.force_level) == ("L", 5.0)
    with session_factory() as db:
        row = db.query(RecordingRow).one()
        assert (row.patient_id, row.kind, row.n_samples, row.file_path) == (
            pid,
            "protocol",
            100,
            str(path),
        )
    with pytest.raises(RecordError):
        r.save_protocol_recording(pid + 1, rec, tmp_path)
