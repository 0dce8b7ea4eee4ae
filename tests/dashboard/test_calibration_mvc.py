"""The wizard's MVC step: cues and manoeuvres, the virtual patient's MVC trials, the per-channel
MVC (pinned to a scipy reference chain), skip/redo, and storage all-or-nothing on a real SQLite
file."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps
from sqlalchemy import select, text

from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.patient.protocol import ProtocolSynthesizer
from myoreach.recording import load_recording
from myoreach.services.calibrations import (
    CalibrationError,
    CalibrationStoreError,
    latest_mvc,
    save_mvc_calibration,
)
from myoreach.storage import AuditEntry, Calibration, RecordingRow
from myoreach_dashboard.calibration_mvc import (
    MVC_MANOEUVRES,
    MVC_TRIAL_DURATION,
    MvcCalibration,
    MvcTrialRun,
    compute_mvc,
    contraction_ratio,
    mvc_cue_at,
    mvc_push_direction,
    one_mvc_trial,
    percent_mvc,
    percent_mvc_line,
)
from myoreach_dashboard.records import PatientInput, PatientRecords

from .conftest import CONSENT

SEED = 4


def test_cues_name_the_muscle_and_count_down() -> None:
    assert set(MVC_MANOEUVRES) == set(CHANNEL_NAMES)
    assert MVC_TRIAL_DURATION == 6.0  # ProtocolSynthesizer.mvc's trial length
    c = mvc_cue_at(0.0, "biceps_brachii")
    assert (c.phase, c.remaining) == ("ready", 1.0)
    assert c.text() == "biceps brachii — get ready to bend the elbow, palm up — 1 s"
    c = mvc_cue_at(1.0, "middle_deltoid")
    assert (c.phase, c.remaining) == ("contract", 4.0)  # 3.5 s left, shown rounded up
    assert "CONTRACT" in c.text() and "lift the arm sideways" in c.text()
    assert (
        mvc_cue_at(4.6, "triceps_brachii").phase,
        mvc_cue_at(5.9, "triceps_brachii").remaining,
    ) == ("relax", 1.0)
    assert mvc_cue_at(6.0, "triceps_brachii").phase == "done"
    assert mvc_cue_at(0.6, "triceps_brachii", scale=0.5).phase == "contract"  # 0.5 s ready
    assert mvc_cue_at(5.4, "triceps_brachii", contract=4.5).phase == "contract"  # 4.5 s hold
    with pytest.raises(ValueError, match="unknown muscle"):
        mvc_cue_at(0.0, "deltoid")
    with pytest.raises(ValueError):
        mvc_cue_at(-1.0, "brachialis")


def test_push_direction_loads_the_muscle_most(grid) -> None:
    k = mvc_push_direction(grid, "middle_deltoid")
    assert 1 <= k <= 8
    i = CHANNEL_NAMES.index("middle_deltoid")
    from myoreach.tasks import DIRECTIONS

    forces = 25.0 * np.asarray(DIRECTIONS[1:])
    act = grid.activations(np.tile([0.0, -0.525], (8, 1)), forces)[:, i]
    assert act[k - 1] == act.max()


@pytest.fixture(scope="module")
def trials(grid) -> dict:
    """The virtual patient's MVC trials of every muscle but the supraspinatus (skipped)."""
    synth = ProtocolSynthesizer(1, SEED, grid, 50.0)
    out = {}
    for m in CHANNEL_NAMES:
        if m == "supraspinatus":
            continue
        run = MvcTrialRun(m, synth, speedup=4.0)
        assert run.quality() is None and run.cue().phase == "ready"
        while not run.done:
            cue = run.step(0.1)
        assert cue.phase == "done" and run.fraction == 1.0
        assert run.quality() is not None
        out[m] = run.recording()
    return out


def test_trials_are_the_protocol_synthesizers(trials, grid) -> None:
    """The in-process MVC is ProtocolSynthesizer.mvc (not a copy): same samples for the same
    patient seed and order of trials."""
    rec = trials["latissimus_dorsi"]
    # one repetition: 1 s rest, 0.5 s rise, a 3-5 s hold, 0.5 s fall, 1 s rest
    assert 6.0 * EMG_FS <= rec.emg.shape[0] <= 8.0 * EMG_FS and rec.emg.shape[1] == 11
    assert rec.label.max() == 0
    ref = one_mvc_trial(ProtocolSynthesizer(1, SEED, grid, 50.0), "latissimus_dorsi")
    np.testing.assert_array_equal(rec.emg, ref.emg)
    for m, r in trials.items():  # every trial shows its muscle contracting
        assert contraction_ratio(r, m, 50.0) > 3.0, m


def _reference_mvc(x: np.ndarray) -> np.ndarray:
    """Independent chain: scipy Butterworth 20-450 Hz order 4, 50 Hz notch Q 30, rectify,
    2nd-order 5 Hz low-pass, 99th percentile."""
    band = sps.butter(4, [20.0, 450.0], btype="bandpass", fs=EMG_FS, output="sos")
    notch = sps.tf2sos(*sps.iirnotch(50.0, 30.0, fs=EMG_FS))
    y = sps.sosfilt(notch, sps.sosfilt(band, x.astype(np.float64), axis=0), axis=0)
    env = sps.sosfilt(sps.butter(2, 5.0, fs=EMG_FS, output="sos"), np.abs(y), axis=0)
    return np.percentile(env, 99.0, axis=0)


def test_mvc_per_channel_from_its_own_trial_and_skipped_estimated(trials) -> None:
    res = compute_mvc(trials, 50.0)
    refs = {m: _reference_mvc(r.emg) for m, r in trials.items()}
    for i, m in enumerate(CHANNEL_NAMES):
        if m in trials:
            assert res.measured[i]
            assert res.mvc[i] == pytest.approx(refs[m][i], rel=1e-9)
    j = CHANNEL_NAMES.index("supraspinatus")
    assert not res.measured[j]
    assert res.mvc[j] == pytest.approx(max(r[j] for r in refs.values()), rel=1e-9)
    # a muscle's own trial gives its channel a larger reference than the other trials do
    b = CHANNEL_NAMES.index("biceps_brachii")
    assert refs["biceps_brachii"][b] > refs["triceps_brachii"][b]
    assert 1e-5 < res.mvc[b] < 5e-3  # tens of µV to mV: a plausible surface EMG envelope
    with pytest.raises(ValueError, match="at least one"):
        compute_mvc({}, 50.0)


def test_percent_mvc_now(trials) -> None:
    x = trials["biceps_brachii"].emg
    b = CHANNEL_NAMES.index("biceps_brachii")
    # pinned to the scipy reference envelope: mean of the window's last quarter / MVC
    band = sps.butter(4, [20.0, 450.0], btype="bandpass", fs=EMG_FS, output="sos")
    notch = sps.tf2sos(*sps.iirnotch(50.0, 30.0, fs=EMG_FS))
    w = x[4000:6000].astype(np.float64)  # 2.0-3.0 s: holding the contraction
    y = sps.sosfilt(notch, sps.sosfilt(band, w, axis=0), axis=0)
    env = sps.sosfilt(sps.butter(2, 5.0, fs=EMG_FS, output="sos"), np.abs(y), axis=0)
    mvc = np.full(11, 2e-4)
    np.testing.assert_allclose(
        percent_mvc(w, mvc, 50.0), 100 * env[-500:].mean(axis=0) / 2e-4, rtol=1e-9
    )
    own = compute_mvc(trials, 50.0).mvc
    hold = percent_mvc(w, own, 50.0)[b]
    rest = percent_mvc(x[:1800], own, 50.0)[b]  # 0-0.9 s: get ready
    assert 40.0 < hold < 101.0 and rest < 10.0, (hold, rest)
    line = percent_mvc_line(percent_mvc(w, own, 50.0))
    assert line.startswith("Muscles now: ") and line.count("%MVC") == 3
    assert "biceps brachii" in line
    with pytest.raises(ValueError):
        percent_mvc(x[:100], own, 50.0)


def test_skip_redo_and_complete(trials) -> None:
    cal = MvcCalibration(50.0)
    assert cal.current == CHANNEL_NAMES[0] and not cal.complete
    cal.accept("latissimus_dorsi", trials["latissimus_dorsi"])
    assert cal.current == "supraspinatus"
    cal.skip("supraspinatus")
    for m in CHANNEL_NAMES[2:]:
        assert cal.current == m
        cal.accept(m, trials[m])
    assert cal.current is None and cal.complete
    cal.redo("biceps_brachii")
    assert cal.current == "biceps_brachii" and not cal.complete
    assert "biceps_brachii" not in cal.trials
    cal.accept("biceps_brachii", trials["biceps_brachii"])
    table = cal.table_markdown()
    assert "| supraspinatus | skipped |" in table and "(estimated)" in table
    assert table.count("| recorded |") == 10
    with pytest.raises(ValueError):
        cal.skip("nope")


@pytest.fixture
def patient(session_factory) -> int:
    records = PatientRecords(session_factory)
    return records.create_patient(PatientInput(code="P-MVC"), consent=CONSENT).id


def test_store_writes_trials_and_calibration(trials, session_factory, patient, tmp_path) -> None:
    res = compute_mvc(trials, 50.0)
    assert latest_mvc(session_factory, patient) is None
    stored = save_mvc_calibration(session_factory, patient, trials, res, tmp_path)
    assert len(stored.files) == 10
    assert {f.name for f in stored.files} == {f"mvc_{m}.npz" for m in trials}
    back = load_recording(stored.files[0])
    np.testing.assert_array_equal(back.emg, trials[stored.files[0].stem[4:]].emg)
    assert back.force_level == 0.0 and back.label.max() == 0
    got = latest_mvc(session_factory, patient)
    assert got is not None and got.id == stored.id
    # a clinician's screen reading it is in the audit log (who, what, whose)
    again = latest_mvc(session_factory, patient, reader="dr.a")
    assert again is not None and again.id == got.id
    with session_factory() as db:
        (entry,) = db.scalars(select(AuditEntry).where(AuditEntry.action == "calibration_read"))
        assert (entry.actor, entry.target) == ("dr.a", f"patient/{patient}")
    np.testing.assert_allclose(got.mvc, res.mvc)
    # the one muscle without a trial is stored, and read back, as estimated
    skipped = tuple(m for m in CHANNEL_NAMES if m not in trials)
    assert len(skipped) == 1 and stored.estimated == skipped and got.estimated == skipped
    with session_factory() as db:
        rows = db.scalars(select(RecordingRow).where(RecordingRow.kind == "mvc")).all()
        assert len(rows) == 10 and all(r.patient_id == patient for r in rows)
        assert {r.file_path for r in rows} == {str(f) for f in stored.files}
        cal = db.scalars(select(Calibration)).one()
        assert cal.channel_names == list(CHANNEL_NAMES) and cal.fs == EMG_FS
        assert cal.estimated_channels == list(skipped)


def test_store_failure_leaves_nothing(trials, session_factory, patient, tmp_path) -> None:
    res = compute_mvc(trials, 50.0)
    with pytest.raises(CalibrationError, match="no patient"):
        save_mvc_calibration(session_factory, 999, trials, res, tmp_path)
    with pytest.raises(CalibrationError, match="no MVC trial"):
        save_mvc_calibration(session_factory, patient, {}, res, tmp_path)
    # the database refuses the calibration row after the files were written
    with session_factory() as db:
        db.execute(
            text(
                "CREATE TRIGGER refuse BEFORE INSERT ON calibrations "
                "BEGIN SELECT RAISE(ABORT, 'disk full'); END"
            )
        )
        db.commit()
    with pytest.raises(CalibrationStoreError, match="disk full"):
        save_mvc_calibration(session_factory, patient, trials, res, tmp_path)
    assert list(tmp_path.rglob("*.npz")) == []
    assert [p for p in tmp_path.rglob("mvc_*") if p.is_dir()] == []
    with session_factory() as db:
        assert db.scalars(select(RecordingRow)).all() == []
        assert db.scalars(select(Calibration)).all() == []
