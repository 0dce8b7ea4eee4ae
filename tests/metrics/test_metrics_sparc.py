"""SPARC against the authors' published value and an independent implementation."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.metrics import compute_metrics, movement_time, n_speed_peaks, resample_uniform, sparc
from myoreach.tasks import get_path


def _sparc_direct(
    v: np.ndarray, fs: float, pad: int = 4, fc: float = 10.0, th: float = 0.05
) -> float:
    """Independent SPARC: explicit DFT at the bins up to fc, arc length by a Python loop."""
    n = v.size
    nfft = 2 ** (int(np.ceil(np.log2(n))) + pad)
    k = np.arange(int(np.floor(fc * nfft / fs)) + 1)
    freqs = k * fs / nfft
    dft = np.exp(-2j * np.pi * np.outer(k, np.arange(n)) / nfft) @ v
    mag = np.abs(dft) / np.abs(v.sum())  # DC is the spectrum's peak for a speed (v >= 0)
    last = max(i for i in range(k.size) if mag[i] >= th)
    f, m = freqs[: last + 1], mag[: last + 1]
    span = f[-1] - f[0]
    total = 0.0
    for i in range(1, f.size):
        total += float(np.hypot((f[i] - f[i - 1]) / span, m[i] - m[i - 1]))
    return -total


def _min_jerk_speed(duration: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(duration * fs) + 1) / fs
    tau = t / duration
    return t, 30.0 * tau**2 * (1.0 - tau) ** 2 / duration


def test_published_gaussian_value() -> None:
    # Doctest of the reference implementation (siva82kb/SPARC, scripts/smoothness.py).
    t = np.arange(-1, 1, 0.01)
    assert sparc(np.exp(-5 * t**2), fs=100.0) == pytest.approx(-1.41403, abs=5e-6)


@pytest.mark.parametrize(("duration", "fs"), [(1.0, 60.0), (2.0, 125.0), (0.8, 100.0)])
def test_min_jerk_matches_independent_implementation(duration: float, fs: float) -> None:
    _, v = _min_jerk_speed(duration, fs)
    value = sparc(v, fs)
    assert value == pytest.approx(_sparc_direct(v, fs), abs=1e-10)
    # A single minimum-jerk reach: ≈ −1.40 whatever its duration.
    assert -1.42 < value < -1.39


def test_multi_peak_profile_is_less_smooth() -> None:
    fs = 100.0
    t, v1 = _min_jerk_speed(1.0, fs)
    single = np.concatenate([v1, v1[:1] * 0, np.zeros(60)])
    two = np.zeros(t.size + 61)
    two[: t.size] += v1
    two[60 : 60 + t.size] += v1  # a second sub-movement 0.6 s later
    assert sparc(two, fs) < sparc(single, fs) - 0.3
    assert n_speed_peaks(single) == 1
    assert n_speed_peaks(two) == 2
    three = np.concatenate([v1, v1, v1])
    assert n_speed_peaks(three) == 3
    assert sparc(three, fs) < sparc(two, fs)


def test_sparc_from_positions_of_a_reach() -> None:
    # A 0.1 m minimum-jerk reach towards target 3 along x, 1 s, sampled at 60 Hz, with rest.
    fs = 60.0
    t = np.arange(int(1.5 * fs) + 1) / fs
    tau = np.clip((t - 0.25) / 1.0, 0.0, 1.0)
    x = 0.1 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    xy = np.column_stack([x, np.full_like(x, -0.525)])
    m = compute_metrics(t, xy, get_path("co-ptp"))
    assert m.n_speed_peaks == 1
    assert -1.6 < m.sparc < -1.39
    assert m.range_error == pytest.approx(0.0, abs=1e-12)  # on leg 3 of the CO-PTP path
    assert m.normalized_path_length == pytest.approx(0.1 / 1.6, rel=1e-9)
    # Movement time: speed above 5 % of the peak 30/16 = 1.875:
    # 30 τ²(1 − τ)² = 0.09375 → τ(1 − τ) = sqrt(0.003125) → τ0 = 0.05933.
    tau0 = (1 - np.sqrt(1 - 4 * np.sqrt(0.003125))) / 2
    assert m.movement_time == pytest.approx(1.0 - 2 * tau0, abs=2.5 / fs)


def test_movement_time_hand_computed() -> None:
    t = np.arange(8.0) * 0.1
    v = np.array([0.0, 0.01, 0.5, 1.0, 0.3, 0.04, 0.06, 0.0])
    assert movement_time(t, v) == pytest.approx(0.6 - 0.2 + 0.0)  # 0.06 > 0.05 at t = 0.6
    assert movement_time(t, v, threshold_fraction=0.2) == pytest.approx(0.4 - 0.2)


def test_non_uniform_sampling_resampled() -> None:
    fs = 100.0
    t, v = _min_jerk_speed(1.0, fs)
    jitter = t + np.concatenate(
        [[0.0], np.random.default_rng(0).uniform(-2e-3, 2e-3, t.size - 2), [0.0]]
    )
    tu, vu, rate = resample_uniform(jitter, v)
    assert rate == pytest.approx(fs, rel=0.05)
    assert np.allclose(np.diff(tu), 1.0 / rate)
    assert vu[0] == v[0]


def test_sparc_bad_input() -> None:
    with pytest.raises(ValueError, match="zero everywhere"):
        sparc(np.zeros(50), 60.0)
    with pytest.raises(ValueError, match="non-negative"):
        sparc(np.array([0.0, -1.0, 0.5]), 60.0)
    with pytest.raises(ValueError, match="fs"):
        sparc(np.ones(10), 0.0)
    with pytest.raises(ValueError, match="at least 3"):
        sparc(np.ones(2), 60.0)
