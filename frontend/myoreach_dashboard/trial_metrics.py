"""Movement metrics of one trial: paper Eq. 16–19 plus SPARC (Balasubramanian et al. 2015).

Interim implementation for the dashboard until :mod:`myoreach.metrics` lands; same names as
the ``trial_metrics`` table columns.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.fft import rfft, rfftfreq
from scipy.signal import find_peaks

from myoreach.tasks import TaskPath


class MetricsError(ValueError):
    """The trajectory cannot be scored (too short, non-finite, not increasing in time)."""


def sparc(
    speed: NDArray[np.float64],
    fs: float,
    pad_level: int = 4,
    fc: float = 10.0,
    amp_th: float = 0.05,
) -> float:
    """Spectral arc length of a speed profile (n,) [m/s] sampled at ``fs`` [Hz] (≤ 0).

    Zero-padded magnitude spectrum normalised to its peak, cut at ``fc`` [Hz] and at the last
    frequency whose magnitude is ≥ ``amp_th``; minus the arc length of that curve with the
    frequency axis normalised to [0, 1].
    """
    n_fft = int(2 ** (np.ceil(np.log2(speed.size)) + pad_level))
    f = rfftfreq(n_fft, d=1.0 / fs)
    mag = np.abs(rfft(speed, n_fft))
    mag = mag / mag.max()
    keep = f <= fc
    f, mag = f[keep], mag[keep]
    above = np.nonzero(mag >= amp_th)[0]
    f, mag = f[above[0] : above[-1] + 1], mag[above[0] : above[-1] + 1]
    if f.size < 2:
        return 0.0
    df = np.diff(f) / (f[-1] - f[0])
    return float(-np.sum(np.sqrt(df**2 + np.diff(mag) ** 2)))


def compute_trial_metrics(
    t: NDArray[np.float64], xy: NDArray[np.float64], path: TaskPath
) -> dict[str, float]:
    """Metrics of a trajectory ``xy`` (n, 2) [m] at times ``t`` (n,) [s] against ``path``.

    Returns a dict with ``smoothness`` λs = v_mean/v_max, ``range_deviation`` λd = 1/(1+Rx)
    with Rx = (1/L)·sqrt(Σ Δs_k²/(N−1)) (Δs_k distance of sample k to the path, L the path
    length), ``normalized_path_length`` λl = L_r/L, ``sparc``, ``n_speed_peaks``,
    ``movement_time`` [s], ``mean_speed`` and ``max_speed`` [m/s].

    Raises:
        MetricsError: fewer than 3 samples, shape mismatch, non-finite values, or time not
            strictly increasing.
    """
    t = np.asarray(t, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or t.shape != (xy.shape[0],):
        raise MetricsError(f"expected t (n,) and xy (n, 2), got {t.shape} and {xy.shape}")
    if xy.shape[0] < 3:
        raise MetricsError(f"need at least 3 samples, got {xy.shape[0]}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
        raise MetricsError("trajectory contains non-finite values")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise MetricsError("time stamps must be strictly increasing")
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    speed = step / dt
    v_max = float(speed.max())
    movement_time = float(t[-1] - t[0])
    mean_speed = float(step.sum() / movement_time)
    deviation = path.distance(xy)
    n = xy.shape[0]
    rx = float(np.sqrt(np.sum(deviation**2) / (n - 1)) / path.length)
    fs = 1.0 / float(np.median(dt))
    peaks, _ = find_peaks(speed, prominence=0.05 * v_max if v_max > 0 else None)
    return {
        "smoothness": mean_speed / v_max if v_max > 0 else 0.0,
        "range_deviation": 1.0 / (1.0 + rx),
        "normalized_path_length": float(step.sum() / path.length),
        "sparc": sparc(speed, fs) if v_max > 0 else 0.0,
        "n_speed_peaks": float(peaks.size),
        "movement_time": movement_time,
        "mean_speed": mean_speed,
        "max_speed": v_max,
    }
