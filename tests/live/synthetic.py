"""A small separable 11-channel recording and a classifier trained on it (for live tests)."""

from __future__ import annotations

import functools

import numpy as np

from myoreach.recording import Recording
from myoreach.signal import PreprocessConfig, preprocess, sliding_windows

FS = 2000.0
SEG = 600  # samples per cue segment (0.3 s)


def cue_recording(n_segments: int = 27, seed: int = 0) -> Recording:
    """Cues cycle 0, 1..8; class k > 0 makes channel k - 1 and k + 1 loud (volts)."""
    rng = np.random.default_rng(seed)
    n = n_segments * SEG
    emg = rng.normal(0.0, 2e-5, size=(n, 11))
    label = np.zeros(n, np.int8)
    for s in range(n_segments):
        k = s % 9
        sl = slice(s * SEG, (s + 1) * SEG)
        label[sl] = k
        if k:
            emg[sl, k - 1] += rng.normal(0.0, 3e-4, SEG)
            emg[sl, (k + 1) % 11] += rng.normal(0.0, 1.5e-4, SEG)
    return Recording(emg=emg.astype(np.float32), label=label, fs=FS)


@functools.cache
def trained_model():
    """LDA on HTD features of the filtered signal, windows 450 / increment 50."""
    from myoreach_models.factory import make_classifier

    rec = cue_recording(36, seed=1)
    filtered = preprocess(rec.emg, PreprocessConfig()).filtered
    w = sliding_windows(filtered, 450, 50)
    ends = np.arange(449, rec.n_samples, 50)[: w.shape[0]]
    y = rec.label[ends].astype(np.int64)
    clf = make_classifier("lda-htd")
    clf.fit(w.astype(np.float32), y)
    return clf
