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
