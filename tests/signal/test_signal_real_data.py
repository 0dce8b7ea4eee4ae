"""The chain on real sEMG: ContractionIntensity S1 (8 channels, 1000 Hz, 60 Hz mains)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from myoreach.signal import (
    PreprocessConfig,
    StreamingPreprocessor,
    WindowBuffer,
    extract_features,
    extract_signal_features,
    mvc_from_envelope,
    preprocess,
    sliding_windows,
)


def _band_power(x: np.ndarray, fs: float, lo: float, hi: float) -> float:
    f, p = sps.welch(x, fs=fs, nperseg=1024, axis=0)
    return float(p[(f >= lo) & (f <= hi)].sum())


def test_real_trial_through_the_chain(contraction_intensity_dir: Path) -> None:
    z = np.load(contraction_intensity_dir / "S1.npz")
    fs = float(z["fs"])
    assert fs == 1000.0
    levels, cls = z["level"], z["cls"]
    i_mvc = int(np.flatnonzero((levels == "MVC") & (cls == 2))[0])
    i_50 = int(np.flatnonzero((levels == "50P") & (cls == 2))[0])
    emg = z["emg"]
    mvc_trial = emg[z["start"][i_mvc] : z["stop"][i_mvc]]
    trial = emg[z["start"][i_50] : z["stop"][i_50]]

    cfg = PreprocessConfig(fs=fs, notch_hz=60.0, notch_harmonics=8)
    mvc = mvc_from_envelope(preprocess(mvc_trial, cfg).envelope)
    out = preprocess(trial, cfg, mvc=mvc)
    assert out.filtered.shape == trial.shape == (trial.shape[0], 8)

    # The band-pass removes what lies below 20 Hz.
    raw_low = _band_power(trial - trial.mean(axis=0), fs, 0.5, 10.0)
    assert _band_power(out.filtered[500:], fs, 0.5, 10.0) < 0.1 * raw_low
    # A 50 % MVC contraction sits below the MVC reference on the flexion channels.
    assert 0.05 < float(np.median(out.envelope[1000:])) < 1.0

    # Streaming over 25-sample chunks (25 ms at 1 kHz) gives the same samples and windows.
    sp = StreamingPreprocessor(cfg, 8, mvc=mvc)
    wb = WindowBuffer(8, 200, 50)
    filt, wins = [], []
    for s in range(0, len(trial), 25):
        p = sp.process(trial[s : s + 25])
        filt.append(p.filtered)
        wins.append(wb.push(p.filtered))
    np.testing.assert_allclose(np.concatenate(filt), out.filtered, rtol=0, atol=1e-12)
    offline = sliding_windows(out.filtered, 200, 50)
    online = np.concatenate(wins)
    np.testing.assert_allclose(online, offline, rtol=0, atol=1e-12)
    feats = extract_features(online, "HTD")
    assert feats.shape == (offline.shape[0], 32)
    assert np.isfinite(feats).all()
    np.testing.assert_allclose(feats, extract_features(offline, "HTD"), rtol=1e-9, atol=1e-12)


def test_htd_with_lda_reproduces_libemg_on_s1(contraction_intensity_dir: Path) -> None:
    """End-to-end check of the feature conventions: our chain + HTD + LDA on S1, protocol
    ``within`` (levels 20P..80P, train reps 1-2, test reps 3-4, windows 200/50), lands on
    LibEMG 2.0.3's published 0.933 (README of the dataset) within 2 points."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    z = dict(np.load(contraction_intensity_dir / "S1.npz"))
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0)
    levels = {"20P", "30P", "40P", "50P", "60P", "70P", "80P"}
    feats, labels, reps = [], [], []
    for i in np.flatnonzero([lv in levels for lv in z["level"]]):
        trial = z["emg"][z["start"][i] : z["stop"][i]]
        f = extract_signal_features(preprocess(trial, cfg).filtered, "HTD", 200, 50)
        feats.append(f)
        labels.append(np.full(len(f), z["cls"][i]))
        reps.append(np.full(len(f), z["rep"][i]))
    x, y, rep = (np.concatenate(a) for a in (feats, labels, reps))
    lda = LinearDiscriminantAnalysis().fit(x[rep <= 2], y[rep <= 2])
    accuracy = lda.score(x[rep >= 3], y[rep >= 3])
    assert accuracy == pytest.approx(0.933, abs=0.02)
