"""Patients, scores, sessions and trial metrics through the real storage models (SQLite)."""

from __future__ import annotations

import json
from datetime import UTC, date, datetime

import pytest

from myoreach.api.export.csv_export import csv_header
from myoreach.storage import AuditEntry, Patient, RobotSample, TrainingSession
from myoreach_dashboard.records import PatientInput, PatientRecords, RecordError, RobotSampleRow

METRICS = {
    "smoothness": 0.8,
    "range_deviation": 0.95,
    "normalized_path_length": 1.02,
    "sparc": -1.6,
    "n_speed_peaks": 3.0,
    "movement_time": 7.5,
    "mean_speed": 0.08,
    "max_speed": 0.1,
}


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
    pid = r.create_patient(PatientInput(code="P-9", age=50, height_cm=172.0)).id
    r.add_score(pid, "FMA-UE", 38.0, date(2026, 1, 5))
    sid = r.start_session(pid, None, "open-loop", "circle")
    r.add_trial(sid, 0, "circle", datetime.now(UTC), "completed", METRICS)
    r.add_trial(sid, 1, "circle", datetime.now(UTC), "stopped", None)
    r.finish_session(sid, "completed")
    d = r.detail(pid)
    assert d.patient.code == "P-9" and d.patient.n_sessions == 1 and d.height_cm == 172.0
    assert [(s.instrument, s.value) for s in d.scores] == [("FMA-UE", 38.0)]
    assert [t.index for t in d.trials] == [0, 1]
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
    pid = r.create_patient(PatientInput(code="P-X"), actor="dr_ada").id
    sid = r.start_session(pid, None, "closed-loop", "sine1", actor="dr_ada")
    r.add_robot_samples(
        sid,
        [
            RobotSampleRow(t=0.1 * k, x=0.01 * k, y=-0.5, intent=3, safety_state="ok")
            for k in range(5)
        ],
    )
    r.add_trial(sid, 0, "sine1", datetime.now(UTC), "completed", METRICS)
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
    assert doc["trials"][0]["metrics"]["smoothness"] == METRICS["smoothness"]
    text = r.export_session(sid, "csv", "dr_ada").decode()
    assert text.splitlines()[0].split(",") == csv_header()
    assert len(text.splitlines()) > 5
    with pytest.raises(RecordError, match="format"):
        r.export_session(sid, "xml", "dr_ada")  # type: ignore[arg-type]
    with pytest.raises(RecordError, match="no session"):
        r.export_session(sid + 1, "csv", "dr_ada")


def test_actions_are_audited_like_the_api(session_factory) -> None:
    r = PatientRecords(session_factory)
    pid, sid = _session_with_samples(r)
    r.export_session(sid, "csv", "dr_ada")
    with session_factory() as db:
        log = [(e.actor, e.action, e.target) for e in db.query(AuditEntry).order_by(AuditEntry.id)]
    assert log == [
        ("dr_ada", "patient_create", f"patient/{pid}"),
        ("dr_ada", "session_create", f"session/{sid}"),
        ("dr_ada", "session_start", f"session/{sid}"),
        ("dr_ada", "session_emergency_stop", f"session/{sid}"),
        ("dr_ada", "export", f"session/{sid}"),
    ]


def test_progress_is_the_apis(session_factory) -> None:
    r = PatientRecords(session_factory)
    pid, _ = _session_with_samples(r)
    p = r.progress(pid)
    assert [(s.path, s.mode) for s in p.series] == [("sine1", "closed-loop")]
    assert p.series[0].points[0].smoothness == METRICS["smoothness"]
    assert r.session_ids(pid) == [p.series[0].points[0].session_id]
    with pytest.raises(RecordError):
        r.progress(pid + 100)


def test_protocol_recording_is_saved_and_registered(session_factory, tmp_path) -> None:
    import numpy as np

    from myoreach.recording import Recording, load_recording
    from myoreach.storage import RecordingRow

    r = PatientRecords(session_factory)
    pid = r.create_patient(PatientInput(code="P-R")).id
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
