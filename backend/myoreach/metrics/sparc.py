"""SPARC, the spectral arc length smoothness of a speed profile.

Port of the authors' reference implementation (``sparc`` in ``scripts/smoothness.py`` of
https://github.com/siva82kb/SPARC), described in S. Balasubramanian, A. Melendez-Calderon,
A. Roby-Brami, E. Burdet, "On the analysis of movement smoothness", J. NeuroEng. Rehabil. 12,
112 (2015), with its standard parameters: zero padding 4, cut-off fc = 10 Hz, amplitude
threshold 0.05. SPARC is negative; closer to 0 is smoother (a minimum-jerk reach gives
≈ −1.40, the authors' Gaussian test profile −1.41403).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.metrics.validation import as_speed, as_times

SPARC_PADLEVEL = 4
SPARC_FC = 10.0
SPARC_AMP_TH = 0.05


def sparc(
    speed: ArrayLike,
    fs: float,
    padlevel: int = SPARC_PADLEVEL,
    fc: float = SPARC_FC,
    amp_th: float = SPARC_AMP_TH,
) -> float:
    """Spectral arc length of a uniformly sampled speed profile (n_samples,) [m/s].

    Args:
        speed: speed samples at rate ``fs``.
        fs: sampling rate [Hz].
        padlevel: zero padding: the FFT has 2^(ceil(log2 n) + padlevel) points.
        fc: largest frequency of the spectrum considered [Hz].
        amp_th: the arc runs up to the last frequency whose normalised magnitude ≥ amp_th.

    Raises:
        ValueError: bad inputs, or a speed profile that is zero everywhere.
    """
    v = as_speed(speed)
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs}")
    if not (np.isfinite(fc) and fc > 0) or not 0.0 < amp_th < 1.0 or padlevel < 0:
        raise ValueError(f"bad SPARC parameters fc={fc}, amp_th={amp_th}, padlevel={padlevel}")
    nfft = int(2 ** (np.ceil(np.log2(v.size)) + padlevel))
    f = np.arange(nfft) * (fs / nfft)
    # A real signal's spectrum is symmetric: rfft gives the bins up to fs/2 exactly as fft.
    mag = np.abs(np.fft.rfft(v, nfft)) if fc < fs / 2 else np.abs(np.fft.fft(v, nfft))
    peak = float(mag.max())
    if peak == 0.0:
        raise ValueError("SPARC is undefined for a speed profile that is zero everywhere")
    mag = mag / peak
    sel = np.nonzero(f[: mag.size] <= fc)[0]
    f_sel, m_sel = f[sel], mag[sel]
    above = np.nonzero(m_sel >= amp_th)[0]
    f_sel = f_sel[above[0] : above[-1] + 1]
    m_sel = m_sel[above[0] : above[-1] + 1]
    if f_sel.size < 2:
        return 0.0
    df = np.diff(f_sel) / (f_sel[-1] - f_sel[0])
    return float(-np.sum(np.sqrt(df * df + np.diff(m_sel) ** 2)))


def resample_uniform(
    t: ArrayLike, values: ArrayLike, fs: float | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Linear resampling of ``values`` (n_samples,) at times ``t`` [s] to a uniform grid.

    ``fs`` [Hz] defaults to 1 / median sample interval. Returns (times, values, fs).
    """
    tt = as_times(t)
    y = np.asarray(values, dtype=np.float64)
    if y.shape != tt.shape:
        raise ValueError(f"{tt.shape[0]} times but values of shape {y.shape}")
    rate = float(1.0 / np.median(np.diff(tt))) if fs is None else float(fs)
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs}")
    n = int(np.floor((tt[-1] - tt[0]) * rate + 1e-9)) + 1
    tu = tt[0] + np.arange(n) / rate
    return tu, np.interp(tu, tt, y), rate


def is_uniform(t: ArrayLike, rtol: float = 1e-6) -> bool:
    """Whether the sample times (n_samples,) [s] are evenly spaced (within ``rtol``)."""
    dt = np.diff(np.asarray(t, dtype=np.float64))
    return bool(np.all(np.abs(dt - dt.mean()) <= rtol * dt.mean()))
