"""The calibration wizard's logic on the virtual patient: an 85 s protocol recording, L/M/R
training with the host's stream spec, registration, and the chain (EMG → host pipeline →
post-processed intent) steering the arm."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.channels import EMG_FS
from myoreach_dashboard.calibration import (
    ProtocolRun,
    held_out_split,
    hold_ids,
    train_region_models,
)
from myoreach_models.model_choice import STATION_ARCH

from .conftest import CONSENT


@pytest.fixture(scope="module")
def recordings(grid) -> dict:
    out = {}
    for region in ("L", "M"):  # one patient (seed 1), two regions
        run = ProtocolRun(region, 10.0, mains_hz=50.0, grid=grid, seed=1)
        while not run.done:
            run.step(0.25)
        out[region] = [run.recording()]
    return out


def test_protocol_recording_has_the_cued_labels(recordings) -> None:
    rec = recordings["M"][0]
    assert rec.emg.shape == (int(85 * EMG_FS), 11) and rec.emg.dtype == np.float32
    assert (rec.region, rec.force_level) == ("M", 10.0)
    phases = rec.label.reshape(17, -1)
    assert np.all(phases == phases[:, :1])  # one class per 5 s phase
    assert phases[:, 0].tolist() == [0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0]
    # The musculoskeletal patient: the middle of a contraction is louder than the middle of
    # rest on its busiest channel, and the channel differs between pushing right (3) and
    # pulling back (6) (lateral work vs adduction, docs/virtual_patient.md).
    x = rec.emg.astype(np.float64).reshape(17, 10000, 11)[:, 3000:8000]
    rms = np.sqrt(np.mean(x**2, axis=1))  # (17 phases, 11)
    rest = rms[0::2].mean(axis=0)
    for phase in (5, 11):  # classes 3 and 6
        assert (rms[phase] / rest).max() > 3
    assert np.argmax(rms[5] / rest) != np.argmax(rms[11] / rest)


def test_step_straddling_a_phase_change_and_quality(grid) -> None:
    run = ProtocolRun("R", 25.0, mains_hz=50.0, grid=grid, seed=1)  # a session of clean sensors
    assert run.quality() is None
    cue = run.step(5.2)  # crosses the 5 s boundary into class 1
    assert (cue.phase, cue.cls, cue.force_level) == (1, 1, 25.0)
    rec = run.recording()
    assert rec.label[: int(5 * EMG_FS)].max() == 0 and rec.label[-1] == 1
    q = run.quality()
    assert q is not None and all(c.ok for c in q)
    with pytest.raises(ValueError):
        run.step(0.0)
    with pytest.raises(ValueError, match="force"):
        ProtocolRun("M", 7.0, 50.0, grid)


@pytest.fixture(scope="module")
def models(recordings) -> list:
    seen: list[tuple[float, str]] = []
    out = train_region_models(recordings, progress=lambda f, m: seen.append((f, m)))
    assert seen[0] == (0.0, f"training region L ({STATION_ARCH})") and seen[-1] == (1.0, "done")
    return out


def test_the_held_out_windows_are_the_end_of_every_cue_hold(recordings) -> None:
    from myoreach.signal import PreprocessConfig
    from myoreach_models.datasets.synthetic import recordings_windows, training_settle

    recs = recordings["L"]
    data = recordings_windows(recs, PreprocessConfig(notch_hz=50.0), settle=training_settle(recs))
    holds = hold_ids(data)
    assert len(np.unique(holds)) == 17  # the protocol's 17 phases of 5 s
    for h in np.unique(holds):  # one class per hold
        assert len(np.unique(data.labels[holds == h])) == 1
    train, test = held_out_split(data)
    assert len(train) + len(test) == len(data)
    assert set(train.labels.tolist()) == set(range(9))  # every class keeps training windows
    assert set(test.labels.tolist()) == set(range(9))
    # in each hold the held-out windows are its last 20 % (by time since the cue)
    since, expected = data.groups["since_cue"], []
    for h in np.unique(holds):
        in_hold = np.flatnonzero(holds == h)
        n_test = max(1, round(0.2 * len(in_hold)))
        assert since[in_hold[-n_test:]].min() > since[in_hold[:-n_test]].max()
        expected.extend(in_hold[-n_test:].tolist())
    np.testing.assert_array_equal(test.windows, data.windows[sorted(expected)])
    assert len(test) == sum(max(1, round(0.2 * np.sum(holds == h))) for h in np.unique(holds))


@pytest.mark.slow
def test_region_models_are_trained_with_accuracy_and_confusion(models) -> None:
    assert [m.region for m in models] == ["L", "M"]
    for m in models:
        assert m.confusion.shape == (9, 9)
        assert m.arch == STATION_ARCH
        assert m.accuracy == pytest.approx(np.trace(m.confusion) / m.confusion.sum())
        # the 95 % Wilson interval, from its formula
        n, k, z = m.n_held_out, np.trace(m.confusion), 1.959963984540054
        centre = (k + z**2 / 2) / (n + z**2)
        half = z * np.sqrt(k * (n - k) / n + z**2 / 4) / (n + z**2)
        assert m.interval == pytest.approx((centre - half, centre + half), abs=1e-9)
        assert m.n_held_out > 40 and m.interval[0] < m.accuracy <= m.interval[1]
        assert m.accuracy > 0.8  # the virtual patient's 9 classes are separable at 10 N
        spec = m.classifier.spec  # what the host checks when it loads the model
        assert (spec.window, spec.increment, spec.fs) == (450, 50, EMG_FS)
        assert spec.preprocessing["notch_hz"] == 50.0
        assert spec.preprocessing["signal"] == "filtered"
    with pytest.raises(ValueError, match="at least one region"):
        train_region_models({})


@pytest.mark.slow
def test_registered_models_are_what_the_live_host_loads(models, db_url, tmp_path) -> None:
    """The live host's own loader (``load_patient_models``) serves the wizard's models."""
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.virtual_model import load_patient_models
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import make_engine, make_session_factory
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_models.registry import ModelRegistry

    engine = make_engine(db_url)
    records = PatientRecords(make_session_factory(engine))
    pid = records.create_patient(PatientInput(code="P-R"), consent=CONSENT).id
    registry = ModelRegistry(engine, tmp_path / "models")
    ids = {
        m.region: registry.register(m.classifier, patient_id=pid, region=m.region) for m in models
    }
    registry.register(models[1].classifier, patient_id=pid, region="R")  # the host needs L/M/R
    config = HostConfig(preprocess=PreprocessConfig(notch_hz=50.0))
    loaded = load_patient_models(engine, tmp_path / "models", pid, config)
    assert set(loaded) == {"L", "M", "R"}
    assert registry.active_row(pid, "L").id == ids["L"]
    w = np.random.default_rng(0).standard_normal((4, 11, 450)).astype(np.float32) * 1e-5
    np.testing.assert_allclose(
        loaded["M"].predict_proba(w), models[1].classifier.predict_proba(w), rtol=1e-6
    )
    engine.dispose()


@pytest.fixture(scope="module")
def trained(models) -> dict:
    return {m.region: m.classifier for m in models}


@pytest.mark.slow
def test_chain_recovers_the_held_direction(trained, grid) -> None:
    from myoreach.tasks import WORKSPACE_CENTER
    from myoreach_dashboard.emg_chain import EmgChain, fill_regions
    from myoreach_dashboard.patient_emg import PatientEmg

    assert fill_regions(trained)["R"] is trained["M"]  # R untrained: nearest is M
    with pytest.raises(ValueError, match="at least one"):
        fill_regions({})
    chain = EmgChain(trained)
    assert (
        chain.intent()[0] == 0
        and chain.push(np.zeros((100, 11), np.float32), WORKSPACE_CENTER) is None
    )
    patient = PatientEmg(grid, seed=1)  # the patient calibrated in region M
    patient.set_hand(WORKSPACE_CENTER)
    for cls in (3, 6, 0):
        for _ in range(60):  # 1 s at 60 Hz
            chain.push(patient.chunk_for(cls, 0.4 if cls else 0.0, 1 / 60), WORKSPACE_CENTER)
        k, p = chain.intent()
        assert p.shape == (9,) and p.sum() == pytest.approx(1.0)
        assert k == cls and chain.last is not None and chain.last.region == "M"
    with pytest.raises(ValueError, match="shape"):
        chain.push(np.zeros((10, 3), np.float32), WORKSPACE_CENTER)
    again = chain.fresh()  # same models, no state: rest until its first window
    assert again.last is None and again.intent()[0] == 0
    assert again.pipeline is not chain.pipeline and again.config == chain.config


@pytest.mark.slow
def test_runner_chain_moves_the_arm_by_the_classified_intent(
    trained, grid, session_factory
) -> None:
    from myoreach_dashboard.emg_chain import EmgChain
    from myoreach_dashboard.patient_emg import PatientEmg
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_dashboard.runner import RunnerError, SessionPlan, SessionRunner
    from myoreach_dashboard.station import LocalStation

    records = PatientRecords(session_factory)
    pid = records.create_patient(PatientInput(code="P-CHAIN"), consent=CONSENT).id
    runner = SessionRunner(LocalStation(speed=0.1), records, patient=PatientEmg(grid, seed=1))
    plan = SessionPlan(pid, None, "open-loop", "sine2", source="chain")
    with pytest.raises(RunnerError, match="trained models"):
        runner.start(plan)
    runner.set_chain(EmgChain(trained))
    runner.start(plan)
    start = runner.station.state().handle_xy
    runner.set_manual_intent(3)  # the person wants to go right
    for _ in range(90):
        s = runner.tick(1 / 60)
        assert s.emg.shape[1] == 11 and 33 <= s.emg.shape[0] <= 34  # the patient's EMG
    assert s.intent == 3 and s.probabilities.argmax() == 3
    assert s.handle_xy[0] - start[0] > 0.07  # ~1.5 s at 0.1 m/s after reaction and windows
    runner.stop()


# --- MVC normalisation of the wizard's models ----------------------------------------------


def _calibration(cal_id: int, mvc, estimated: tuple[str, ...] = ()) -> object:
    from datetime import UTC, datetime

    from myoreach.services.calibrations import StoredCalibration

    return StoredCalibration(cal_id, np.asarray(mvc, float), (), datetime.now(UTC), estimated)


def test_mvc_plan_normalises_a_region_only_when_every_recording_has_a_calibration() -> None:
    from myoreach_dashboard.calibration import mvc_plan

    rec = object()  # mvc_plan only counts recordings
    a, b = _calibration(3, np.full(11, 2e-4)), _calibration(4, np.full(11, 3e-4))
    recs = {"L": [rec, rec], "M": [rec, rec], "R": [rec]}
    cals = {"L": [a, b], "M": [a, None]}  # R: recorded before any MVC step
    refs, lines = mvc_plan(recs, cals)
    assert set(refs) == {"L"}
    np.testing.assert_array_equal(np.vstack(refs["L"]), np.vstack([a.mvc, b.mvc]))
    assert "calibration 3, 4" in lines[0] and lines[0].startswith("Region L")
    assert "1 of 2 recordings" in lines[1] and "1 of 1 recordings" in lines[2]
    assert "estimated" not in lines[0]
    off, lines = mvc_plan(recs, cals, enabled=False)
    assert off == {} and all("normalisation off" in line for line in lines)
    # a calibration with skipped muscles: the line names them (once, across recordings)
    c = _calibration(5, np.full(11, 2e-4), ("triceps_brachii", "biceps_brachii"))
    d = _calibration(6, np.full(11, 2e-4), ("biceps_brachii",))
    _, lines = mvc_plan({"M": [rec, rec]}, {"M": [c, d]})
    assert lines == [
        "Region M: divided by the MVC step (calibration 5, 6; estimated, not measured: biceps "
        "brachii, triceps brachii (their %MVC reads high)); live, the host divides by the "
        "patient's latest calibration."
    ]


@pytest.fixture(scope="module")
def mvc_reference(grid) -> np.ndarray:
    """The MVC step of the recorded patient (seed 1), as the wizard's MVC panel records it."""
    from myoreach.channels import CHANNEL_NAMES
    from myoreach.patient.protocol import ProtocolSynthesizer
    from myoreach.signal.mvc_reference import compute_mvc
    from myoreach_dashboard.calibration_mvc import one_mvc_trial

    synth = ProtocolSynthesizer(1, 1, grid, 50.0)
    trials = {m: one_mvc_trial(synth, m) for m in CHANNEL_NAMES}
    return compute_mvc(trials, 50.0).mvc


@pytest.mark.slow
def test_mvc_models_take_fractions_of_mvc_and_the_host_rescales_by_the_new_day(
    recordings, mvc_reference, db_url, tmp_path
) -> None:
    """Region L trained on MVC-normalised windows, M raw. On another day the electrodes have
    other gains and the MVC step sees them: the host, dividing by that day's calibration, gives
    the same outputs as on the training day."""
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.virtual_model import load_patient_models
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import Calibration, make_engine, make_session_factory
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_models.datasets.mvc_normalisation import MVC_KEY
    from myoreach_models.registry import ModelRegistry

    ref = mvc_reference
    out = train_region_models(recordings, mvc={"L": [ref]})
    by = {m.region: m for m in out}
    assert by["L"].classifier.spec.preprocessing.get(MVC_KEY) is True
    assert MVC_KEY not in by["M"].classifier.spec.preprocessing and by["M"].mvc is None
    assert by["L"].accuracy > 0.8
    np.testing.assert_array_equal(by["L"].mvc, ref)
    w = np.random.default_rng(2).standard_normal((6, 11, 450)).astype(np.float32) * 3e-5
    scaled = (w * (5e-4 / ref)[None, :, None]).astype(np.float32)  # every MVC -> 0.5 mV
    expected = by["L"].classifier.predict_proba(scaled)
    np.testing.assert_allclose(by["L"].live_model().predict_proba(w), expected, rtol=1e-6)
    assert by["M"].live_model() is by["M"].classifier

    engine = make_engine(db_url)
    factory = make_session_factory(engine)
    pid = PatientRecords(factory).create_patient(PatientInput(code="P-MVC"), consent=CONSENT).id
    registry = ModelRegistry(engine, tmp_path / "models")
    for m in out:
        registry.register(m.classifier, patient_id=pid, region=m.region)
    gains = np.exp(np.random.default_rng(3).normal(0.0, 0.3, 11))  # sensors re-placed
    with factory() as db:
        db.add(
            Calibration(
                patient_id=pid,
                mvc=list(ref * gains),
                channel_names=list(by["L"].classifier.spec.channel_names),
                fs=EMG_FS,
            )
        )
        db.commit()
    config = HostConfig(preprocess=PreprocessConfig(notch_hz=50.0))
    loaded = load_patient_models(engine, tmp_path / "models", pid, config)
    day2 = (w * gains[None, :, None]).astype(np.float32)
    np.testing.assert_allclose(loaded["L"].predict_proba(day2), expected, rtol=1e-5)
    raw_m = by["M"].classifier.predict_proba(w)
    np.testing.assert_allclose(loaded["M"].predict_proba(w), raw_m, rtol=1e-6)
    engine.dispose()
    with pytest.raises(ValueError, match="0 MVC references for 1 recordings"):
        train_region_models(recordings, mvc={"M": []})
    with pytest.raises(ValueError, match="region L"):
        train_region_models(recordings, mvc={"L": [np.zeros(11)]})


def test_a_network_reports_every_epoch_to_the_wizards_progress_bar() -> None:
    """The wizard offers the networks too; they train for minutes, so the bar moves with
    every epoch (of every network of an ensemble), not only from region to region."""
    from myoreach_dashboard.calibration import report_epochs
    from myoreach_models.factory import make_classifier
    from myoreach_models.neural import TrainingOptions

    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(3), 40)
    windows = (rng.normal(0, 1e-4, (120, 11, 450)) * (1 + labels)[:, None, None]).astype(
        np.float32
    )
    options = TrainingOptions(epochs=3, patience=0, threads=1)
    seen: list[tuple[float, str]] = []
    ensemble = make_classifier("lda-td7+cnn+mlcnn", options=options)
    assert report_epochs(ensemble, lambda f, m: seen.append((f, m))) == 2  # the LDA: none
    ensemble.fit(windows[::2], labels[::2], (windows[1::2], labels[1::2]))
    assert [round(f, 3) for f, _ in seen] == [round(k / 6, 3) for k in range(1, 7)]
    assert seen[0][1].startswith("cnn 1/2 epoch 1/3, validation ")
    assert seen[-1][1].startswith("mlcnn 2/2 epoch 3/3")
    assert report_epochs(make_classifier(STATION_ARCH), lambda f, m: None) == 0
