"""Host intent pipeline: chunking does not change the intents; regions follow the cursor."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.live.host_pipeline import HostConfig, HostConfigError, IntentPipeline

from .synthetic import cue_recording, trained_model


def run_chunks(pipe: IntentPipeline, emg: np.ndarray, size: int) -> list:
    out = []
    for start in range(0, emg.shape[0], size):
        out.extend(pipe.process(emg[start : start + size], 0.0))
    return out


def test_intents_independent_of_chunking_and_mostly_right():
    rec = cue_recording(18, seed=5)
    a = run_chunks(IntentPipeline({"*": trained_model()}), rec.emg, 50)
    b = run_chunks(IntentPipeline({"*": trained_model()}), rec.emg, 137)
    assert len(a) == len(b) == (rec.n_samples - 450) // 50 + 1
    assert [d.window_end_index for d in a] == list(range(449, rec.n_samples, 50))
    assert [d.cls for d in a] == [d.cls for d in b]
    np.testing.assert_allclose(
        [d.probabilities for d in a], [d.probabilities for d in b], rtol=0, atol=1e-9
    )
    truth = rec.label[[d.window_end_index for d in a]]
    assert np.mean(np.array([d.cls for d in a]) == truth) > 0.75
    for d in a:
        assert len(d.probabilities) == 9 and abs(sum(d.probabilities) - 1) < 1e-9
        assert 0.0 <= d.intensity <= 1.0
        s = d.stamps
        assert s["received"] <= s["preprocessed"] <= s["windowed"] <= s["classified"]
        assert s["classified"] <= s["postprocessed"]
    # rest windows are quieter than movement windows
    rest = [d.intensity for d, t in zip(a, truth, strict=True) if t == 0]
    move = [d.intensity for d, t in zip(a, truth, strict=True) if t != 0]
    assert np.mean(rest) < 0.5 * np.mean(move)


class FixedModel:
    """Always the same class (to see which region's model ran)."""

    def __init__(self, cls: int) -> None:
        self.classes_ = np.arange(9)
        self.cls = cls

    def predict_proba(self, windows):
        out = np.zeros((windows.shape[0], 9))
        out[:, self.cls] = 1.0
        return out


def test_region_model_follows_cursor():
    pipe = IntentPipeline({"L": FixedModel(7), "M": FixedModel(1), "R": FixedModel(3)})
    x = (np.random.default_rng(0).standard_normal((450, 11)) * 1e-5).astype(np.float32)
    got = []
    for cursor in ((-0.25, -0.525), (0.0, -0.525), (0.25, -0.525)):
        pipe.set_cursor(cursor)
        d = pipe.process(x[:50] if got else x, 0.0)
        got.append((d[-1].region, d[-1].cls))
    assert got == [("L", 7), ("M", 1), ("R", 3)]


def test_missing_region_or_unfitted_model():
    with pytest.raises(HostConfigError, match="region"):
        IntentPipeline({"L": FixedModel(1), "M": FixedModel(1)})
    unfitted = FixedModel(1)
    unfitted.classes_ = None
    with pytest.raises(HostConfigError, match="not fitted"):
        IntentPipeline({"*": unfitted})


def test_rejection_and_vote():
    class Unsure(FixedModel):
        def predict_proba(self, windows):
            out = np.full((windows.shape[0], 9), 0.4 / 8)
            out[:, 4] = 0.6
            return out

    x = (np.random.default_rng(1).standard_normal((450, 11)) * 1e-5).astype(np.float32)
    assert IntentPipeline({"*": Unsure(4)}, HostConfig(threshold=0.7)).process(x, 0)[0].cls == 0
    assert IntentPipeline({"*": Unsure(4)}, HostConfig(threshold=0.5)).process(x, 0)[0].cls == 4


def test_a_stream_without_signal_is_rest_whatever_the_model_says():
    """A flat stream (an amplifier off, a cable out) makes some models sure of a movement:
    the LS9 features of a zero window land far outside the training data."""
    from myoreach_models.factory import make_classifier

    rng = np.random.default_rng(0)
    w = (rng.standard_normal((180, 11, 450)) * 1e-4).astype(np.float32)
    clf = make_classifier("lda-ls9-log-aug")
    clf.fit(w, np.arange(180) % 9)
    zeros = np.zeros((1, 11, 450), np.float32)
    assert np.argmax(clf.predict_proba(zeros)) != 0  # the model alone: a movement
    pipe = IntentPipeline({"*": clf})
    out = run_chunks(pipe, np.zeros((2000, 11), np.float32), 50)
    assert out and all(d.cls == 0 and d.probabilities[0] == 1.0 for d in out)
    # a live signal again: the model decides (noise 0.5 µV RMS on one channel is a signal)
    quiet = np.zeros((2000, 11), np.float32)
    quiet[:, 4] = rng.standard_normal(2000) * 5e-7
    assert any(d.probabilities[0] < 1.0 for d in run_chunks(pipe, quiet, 50)[10:])
