"""Frequency response of the chain: the designed cascade, and gains measured on sinusoids."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

from myoreach.signal.config import PreprocessConfig
from myoreach.signal.errors import SignalError
from myoreach.signal.filters import design_cleaning
from myoreach.signal.preprocess import preprocess


def design_response_db(cfg: PreprocessConfig, freqs: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Gain of the band-pass + notch cascade at ``freqs`` [Hz], from its design [dB].

    Returns:
        (n_freqs,) gain [dB] (-inf exactly at a notch centre is clipped to -300 dB).
    """
    f = np.asarray(freqs, dtype=np.float64)
    _, h = sps.sosfreqz(design_cleaning(cfg), worN=f, fs=cfg.fs)
    return np.asarray(20.0 * np.log10(np.maximum(np.abs(h), 1e-15)), dtype=np.float64)


def measured_gain_db(
    cfg: PreprocessConfig, freq: float, seconds: float = 4.0, settle: float = 3.0
) -> float:
    """Gain of :func:`~myoreach.signal.preprocess.preprocess` on a unit sinusoid at ``freq``
    [Hz]: output RMS over input RMS after ``settle`` [s] of transients [dB].

    Raises:
        SignalError: freq not in (0, fs/2), or settle >= seconds.
    """
    if not 0.0 < freq < cfg.nyquist:
        raise SignalError(f"freq must be in (0, {cfg.nyquist}) Hz, got {freq}")
    if not 0.0 <= settle < seconds:
        raise SignalError(f"need 0 <= settle < seconds, got settle={settle}, seconds={seconds}")
    t = np.arange(round(seconds * cfg.fs)) / cfg.fs
    x = np.sin(2.0 * np.pi * freq * t)[:, None]
    y = preprocess(x, cfg).filtered[:, 0]
    tail = slice(round(settle * cfg.fs), None)
    ratio = float(np.std(y[tail]) / np.std(x[tail, 0]))
    return 20.0 * math.log10(max(ratio, 1e-15))
