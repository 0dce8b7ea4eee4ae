"""The calibration wizard's logic: a full 85 s protocol recording and L/M/R model training."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.channels import EMG_FS
from myoreach_dashboard.calibration import ProtocolRun, train_region_models


@pytest.fixture(scope="module")
def recordings() -> dict:
    out = {}
    for i, region in enumerate(("L", "M")):
        run = ProtocolRun(region, 10.0, mains_hz=50.0, seed=i)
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
    # Active phases are louder than rest (demo EMG: rest 5 µV, active up to 5 + 60 µV).
    rms = np.sqrt(np.mean(rec.emg.astype(np.float64) ** 2, axis=0))
    rest = np.sqrt(np.mean(rec.emg[rec.label == 0].astype(np.float64) ** 2))
    assert rms.max() > 3 * rest


def test_step_straddling_a_phase_change_and_quality() -> None:
    run = ProtocolRun("R", 25.0, mains_hz=50.0)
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
        ProtocolRun("M", 7.0, 50.0)


@pytest.mark.slow
def test_region_models_are_trained_with_accuracy_and_confusion(recordings) -> None:
    seen: list[tuple[float, str]] = []
    models = train_region_models(recordings, progress=lambda f, m: seen.append((f, m)))
    assert [m.region for m in models] == ["L", "M"]
    for m in models:
        assert m.confusion.shape == (9, 9)
        assert m.accuracy == pytest.approx(np.trace(m.confusion) / m.confusion.sum())
        assert m.accuracy > 0.8  # the demo EMG's cosine tuning separates the 9 classes
    assert seen[0] == (0.0, "training region L") and seen[-1] == (1.0, "done")
    with pytest.raises(ValueError, match="at least one region"):
        train_region_models({})


@pytest.fixture(scope="module")
def trained(recordings) -> dict:
    return {m.region: m.classifier for m in train_region_models(recordings)}


@pytest.mark.slow
def test_decoder_recovers_the_held_direction(trained) -> None:
    from myoreach.tasks import WORKSPACE_CENTER
    from myoreach_dashboard.demo_emg import DemoEmg
    from myoreach_dashboard.emg_decoder import EmgIntentDecoder

    decoder = EmgIntentDecoder(trained)
    assert decoder.decode(WORKSPACE_CENTER) is None  # no window yet
    assert decoder.region_for(np.array([0.25, -0.525])) == "M"  # R untrained: nearest is M
    emg = DemoEmg(seed=7)
    for cls in (3, 6, 0):
        for _ in range(30):
            decoder.push(emg.chunk(cls, 33, gain=10.0 / 25.0))
        p = decoder.decode(WORKSPACE_CENTER)
        assert p is not None and p.shape == (9,) and p.sum() == pytest.approx(1.0)
        assert int(np.argmax(p)) == cls
    with pytest.raises(ValueError, match="shape"):
        decoder.push(np.zeros((10, 3)))


@pytest.mark.slow
def test_runner_chain_moves_the_arm_by_the_classified_intent(trained, session_factory) -> None:
    from myoreach_dashboard.emg_decoder import EmgIntentDecoder
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_dashboard.runner import RunnerError, SessionPlan, SessionRunner
    from myoreach_dashboard.station import LocalStation

    records = PatientRecords(session_factory)
    pid = records.create_patient(PatientInput(code="P-CHAIN")).id
    runner = SessionRunner(LocalStation(speed=0.1), records)
    plan = SessionPlan(pid, None, "open-loop", "sine2", source="chain")
    with pytest.raises(RunnerError, match="trained models"):
        runner.start(plan)
    runner.set_decoder(EmgIntentDecoder(trained))
    runner.start(plan)
    start = runner.station.state().handle_xy
    runner.set_manual_intent(3)  # the person wants to go right
    for _ in range(60):
        s = runner.tick(1 / 60)
    assert s.intent == 3 and s.probabilities.argmax() == 3
    assert s.handle_xy[0] - start[0] > 0.07  # ~1 s at 0.1 m/s after the first window
    runner.stop()
