"""Optional zero-phase low-pass of a logged trajectory before its speed metrics (offline only)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

from myoreach.metrics.validation import as_trajectory

#: Order of the Butterworth low-pass (applied forwards and backwards: effective order 4).
LOWPASS_ORDER = 2


def lowpass_positions(
    t: ArrayLike, xy: ArrayLike, cutoff_hz: float, order: int = LOWPASS_ORDER
) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass of positions (n_samples, 2) [m] sampled at ``t`` [s].

    Meant for recorded sessions (it looks ahead in time), to keep sensor noise out of speed
    peaks and λs. The rate is 1 / median interval; non-uniform samples are treated as uniform
    at that rate, so resample badly jittered logs first.

    Raises:
        ValueError: cut-off not in (0, fs/2), or too few samples for the filter's padding.
    """
    tt, p = as_trajectory(t, xy)
    fs = float(1.0 / np.median(np.diff(tt)))
    if not (np.isfinite(cutoff_hz) and 0.0 < cutoff_hz < fs / 2.0):
        raise ValueError(f"low-pass cut-off must be in (0, {fs / 2:.6g}) Hz, got {cutoff_hz}")
    sos = butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
    padlen = 3 * (2 * sos.shape[0] + 1)
    if p.shape[0] <= padlen:
        raise ValueError(f"low-pass needs more than {padlen} samples, got {p.shape[0]}")
    return np.asarray(sosfiltfilt(sos, p, axis=0), dtype=np.float64)
