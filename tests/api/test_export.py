"""Exports read back: CSV, JSON, EDF+ (pyedflib); audit entries; bounded memory."""

from __future__ import annotations

import csv
import io
import tracemalloc
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np
import pyedflib
import pytest
from sqlalchemy import insert

from myoreach.channels import CHANNEL_NAMES
from myoreach.services.export import (
    edf_label,
    iter_session_csv,
    iter_session_json,
    write_session_edf,
)
from myoreach.storage import (
    IntentRow,
    Patient,
    RobotSample,
    SessionEvent,
    TrainingSession,
    Trial,
    make_emg_chunk,
    make_engine,
    make_session_factory,
    upgrade_database,
)

from .conftest import LiveServer
from .seed import SeededTimeSeries, add_patient, add_session, add_time_series, metrics_row


@pytest.fixture(scope="module")
def exported(live: LiveServer) -> tuple[int, SeededTimeSeries]:
    pid = add_patient(live.db, "EXP-1")
    sid = add_session(
        live.db,
        pid,
        trial_metrics=[
            metrics_row(0.5, 0.9, 1.1, -2.0, 0.95),
            metrics_row(0.6, 0.8, 1.05, -1.8, None),
        ],
    )
    return sid, add_time_series(live.db, sid, seconds=2.5)


def test_edf_labels_fit() -> None:
    labels = [edf_label(n) for n in CHANNEL_NAMES]
    assert all(len(lab) <= 16 for lab in labels) and len(set(labels)) == 11
    assert labels[6] == "post_deltoid" and labels[4] == "biceps_brachii"


def test_csv_export(clin: httpx.Client, exported) -> None:
    sid, ts = exported
    r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "csv"})
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/csv")
    assert f"session-{sid}.csv" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    by = {
        k: [row for row in rows if row["record"] == k]
        for k in ("robot", "intent", "event", "trial")
    }
    assert len(by["robot"]) == len(ts.robot) == 150
    assert len(by["intent"]) == len(ts.intents) == 50
    assert [e["kind"] for e in by["event"]] == ["calibration_done"]
    assert [t["trial_index"] for t in by["trial"]] == ["0", "1"]
    for row, (t, x, y) in zip(by["robot"], ts.robot, strict=True):
        assert (float(row["t"]), float(row["x"]), float(row["y"])) == (t, x, y)  # exact
        assert (float(row["fx"]), float(row["fy"])) == (1.5, -0.5)
    assert [int(i["intent_class"]) for i in by["intent"]] == [c for _, c in ts.intents]
    probs = [float(v) for v in by["intent"][12]["probabilities"].split()]
    assert probs == [0.0, 1.0] + [0.0] * 7
    assert float(by["trial"][0]["smoothness"]) == 0.5
    assert by["trial"][1]["classifier_accuracy"] == ""
    # passes stored before their assistance was kept: empty, not a made-up 0 and 1
    assert (by["trial"][0]["guidance"], by["trial"][0]["speed"]) == ("", "")


def test_json_export(clin: httpx.Client, exported) -> None:
    sid, ts = exported
    r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "json"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    doc = r.json()
    assert doc["format"] == "myoreach.session" and doc["version"] == 1
    assert doc["session"]["id"] == sid and doc["session"]["path"] == "circle"
    assert [(s["t"], s["x"], s["y"]) for s in doc["robot_samples"]] == ts.robot
    assert [(i["t"], i["intent_class"]) for i in doc["intents"]] == ts.intents
    assert doc["intents"][0]["probabilities"][0] == 1.0
    assert [t["metrics"]["smoothness"] for t in doc["trials"]] == [0.5, 0.6]
    assert doc["session"]["assistance"] is None  # the published session's
    assert [(t["guidance"], t["speed"], t["assistance_note"]) for t in doc["trials"]] == [
        (None, None, "")] * 2  # fmt: skip
    assert doc["events"] == [{"t": 0.25, "kind": "calibration_done", "payload": {"ok": True}}]


def test_edf_export(clin: httpx.Client, exported, tmp_path: Path) -> None:
    sid, ts = exported
    r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "edf"})
    assert r.status_code == 200, r.text
    path = tmp_path / "s.edf"
    path.write_bytes(r.content)
    with pyedflib.EdfReader(str(path)) as f:
        assert f.signals_in_file == 11
        assert f.getSignalLabels() == [edf_label(n) for n in CHANNEL_NAMES]
        assert f.file_duration == 3  # 2.5 s of EMG in 1-s records, last one padded
        n = ts.emg.shape[0]
        for ch in range(11):
            assert f.getSampleFrequency(ch) == 2000.0
            assert f.getPhysicalDimension(ch) == "uV"
            lsb = (f.getPhysicalMaximum(ch) - f.getPhysicalMinimum(ch)) / 65535
            got = f.readSignal(ch)
            assert got.shape == (6000,)
            np.testing.assert_allclose(got[:n], ts.emg[:, ch] * 1e6, atol=lsb)
            assert np.all(np.abs(got[n:]) <= lsb)  # zero padding
        onsets, _durations, texts = f.readAnnotations()
    notes = dict(zip(texts, onsets, strict=False))
    assert notes["trial 0 start"] == pytest.approx(1.0)
    assert "trial 1 start" not in notes  # at 3.0 s: after the last EMG record, dropped
    assert notes["trial 0 end"] == pytest.approx(2.0)
    assert notes["event calibration_done"] == pytest.approx(0.25)
    intent_notes = sorted(
        (o, t) for t, o in zip(texts, onsets, strict=True) if t.startswith("intent")
    )
    assert intent_notes == [
        (0.0, "intent 0 rest"),
        (0.5, "intent 1 forward"),
        (1.0, "intent 2 forward-right"),
        (1.5, "intent 3 right"),
        (2.0, "intent 4 back-right"),
    ]


def test_edf_without_emg_is_404(clin: httpx.Client, live: LiveServer) -> None:
    sid = add_session(live.db, add_patient(live.db, "EXP-NOEMG"))
    r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "edf"})
    assert r.status_code == 404 and "no EMG" in r.json()["error"]["message"]
    assert clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "xls"}).status_code == 422


def test_exports_are_audited(clin: httpx.Client, admin: httpx.Client, exported) -> None:
    sid, _ = exported
    clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "json"})
    page = admin.get("/api/v1/audit", params={"limit": 200}).json()
    exports = [
        e for e in page["items"] if e["action"] == "export" and e["target"] == f"session/{sid}"
    ]
    assert {e["detail"]["format"] for e in exports} >= {"json"}
    assert all(e["actor"] == "clin" for e in exports)
    assert exports[0]["at"] >= exports[-1]["at"]  # newest first
    assert any(e["action"] == "login_failed" or e["action"] == "login" for e in page["items"])


def _peak(factory, make) -> tuple[int, int]:
    """(peak traced bytes, output chars) of one export, after a warm-up run."""
    with factory() as db:
        for _ in make(db):  # warm-up: statement caches, imports
            pass
        tracemalloc.start()
        total = 0
        for piece in make(db):
            total += len(piece)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return peak, total


def test_an_export_needs_the_patients_data_export_consent(
    clin: httpx.Client, admin: httpx.Client, live: LiveServer
) -> None:
    """A treatment consent lets the station record the sessions, not hand them out: every
    format is refused (409, the reason), nothing is sent, the attempt is audited; once the
    patient's data-export consent is recorded, the same export goes out."""
    pid = add_patient(live.db, "EXP-NOCONSENT", scopes=("treatment",))
    sid = add_session(live.db, pid, trial_metrics=[metrics_row(0.5, 0.9, 1.1, -2.0, None)])
    for fmt in ("csv", "json", "edf"):
        r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": fmt})
        assert r.status_code == 409, (fmt, r.text[:200])
        assert "no data export consent" in r.json()["error"]["message"]
        assert "content-disposition" not in r.headers
    items = admin.get("/api/v1/audit", params={"limit": 200}).json()["items"]
    refused = [e for e in items if e["target"] == f"session/{sid}"]
    assert sorted(e["detail"]["format"] for e in refused) == ["csv", "edf", "json"]
    assert {e["action"] for e in refused} == {"export_refused"}
    r = clin.post(f"/api/v1/patients/{pid}/consents",
                  json={"given_on": "2026-02-01", "scopes": ["data_export"]})  # fmt: skip
    assert r.status_code == 201, r.text
    r = clin.get(f"/api/v1/sessions/{sid}/export", params={"format": "csv"})
    assert r.status_code == 200 and r.text.startswith("record,")


def test_exports_stream_in_bounded_memory(tmp_path: Path) -> None:
    """Peak memory depends on the page size, not on the session length."""
    url = f"sqlite:///{tmp_path / 'big.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    factory = make_session_factory(engine)
    sids = []
    with factory() as db:
        p = Patient(code="BIG")
        db.add(p)
        db.flush()
        for n in (1_500, 6_000):
            s = TrainingSession(patient_id=p.id, mode="open-loop", path="circle")
            db.add(s)
            db.flush()
            db.execute(
                insert(RobotSample),
                [
                    {
                        "session_id": s.id,
                        "t": i / 60,
                        "x": 0.1,
                        "y": -0.5,
                        "vx": 0.0,
                        "vy": 0.0,
                        "fx": 1.0,
                        "fy": 2.0,
                        "intent": 1,
                        "safety_state": "ok",
                    }
                    for i in range(n)
                ],
            )
            sids.append(s.id)
        db.commit()
    makers = {
        "csv": lambda sid: lambda db: iter_session_csv(db, sid, page=150),
        "json": lambda sid: (
            lambda db: iter_session_json(db, db.get(TrainingSession, sid), page=150)
        ),
    }
    for name, maker in makers.items():
        peak_small, total_small = _peak(factory, maker(sids[0]))
        peak_big, total_big = _peak(factory, maker(sids[1]))
        assert total_big > 3.9 * total_small
        assert peak_big < 1.3 * peak_small, (name, peak_small, peak_big)
        assert peak_big < total_big  # the whole document is never held
    engine.dispose()


def test_edf_keeps_every_annotation_when_dense(tmp_path: Path) -> None:
    """300 intent changes in 3 s exceed what 1-s records hold: shorter records are used."""
    url = f"sqlite:///{tmp_path / 'dense.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    rng = np.random.default_rng(3)
    emg = rng.uniform(-1e-3, 1e-3, (6000, 11)).astype(np.float32)
    with make_session_factory(engine)() as db:
        p = Patient(code="DENSE")
        db.add(p)
        db.flush()
        s = TrainingSession(patient_id=p.id, mode="open-loop", path="circle")
        db.add(s)
        db.flush()
        db.add(make_emg_chunk(emg, seq=0, t0=0.0, fs=2000.0, session_id=s.id))
        db.add_all(
            [
                IntentRow(session_id=s.id, t=i * 0.01, intent_class=i % 2, intensity=0.1)
                for i in range(300)
            ]
        )
        db.commit()
        assert write_session_edf(db, s, tmp_path / "d.edf") == 6000
    engine.dispose()
    with pyedflib.EdfReader(str(tmp_path / "d.edf")) as f:
        onsets, _, texts = f.readAnnotations()
        assert f.getSampleFrequency(0) == 2000.0
        assert f.datarecord_duration < 1.0
        got = f.readSignal(3)
        lsb = (f.getPhysicalMaximum(3) - f.getPhysicalMinimum(3)) / 65535
    assert len(texts) == 300
    np.testing.assert_allclose(onsets, np.arange(300) * 0.01, atol=1e-4)
    np.testing.assert_allclose(got[:6000], emg[:, 3] * 1e6, atol=lsb)


def test_edf_trial_events_on_the_emg_clock(tmp_path: Path) -> None:
    """With trial_start/trial_end events (as the live recorder writes them, on the EMG's
    clock, here a raw monotonic time), the boundaries come from the events."""
    url = f"sqlite:///{tmp_path / 'ev.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    t0 = 5000.0  # raw monotonic clock of the station
    with make_session_factory(engine)() as db:
        p = Patient(code="EV")
        db.add(p)
        db.flush()
        s = TrainingSession(
            patient_id=p.id,
            mode="open-loop",
            path="circle",
            started_at=datetime(2026, 1, 1, tzinfo=UTC),
        )
        db.add(s)
        db.flush()
        db.add(
            make_emg_chunk(
                np.zeros((4000, 11), np.float32), seq=0, t0=t0, fs=2000.0, session_id=s.id
            )
        )
        db.add_all(
            [
                SessionEvent(
                    session_id=s.id, t=t0 + 0.5, kind="trial_start", payload={"detail": "0:circle"}
                ),
                SessionEvent(
                    session_id=s.id, t=t0 + 1.5, kind="trial_end", payload={"detail": "0"}
                ),
            ]
        )
        db.add(
            Trial(
                session_id=s.id,
                index=0,
                path="circle",
                status="completed",
                started_at=datetime(2026, 1, 1, 0, 0, 1, tzinfo=UTC),
            )
        )
        db.commit()
        write_session_edf(db, s, tmp_path / "e.edf")
    engine.dispose()
    with pyedflib.EdfReader(str(tmp_path / "e.edf")) as f:
        onsets, _, texts = f.readAnnotations()
    assert list(texts) == ["event trial_start 0:circle", "event trial_end 0"]
    np.testing.assert_allclose(onsets, [0.5, 1.5])
