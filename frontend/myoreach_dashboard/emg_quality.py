"""Live EMG quality check: flat or saturated channels and mains noise, per channel.

Run on the last window of raw EMG (n_samples, 11) [V] during recording. A channel is

- **flat** when its standard deviation is below ``flat_std`` (electrode off, cable broken);
- **saturated** when at least ``saturated_fraction`` of its samples sit at the amplifier
  limit ``±clip_level`` (within 0.1 %);
- **noisy** (mains) when the power within ±1 bin of the mains frequency and its first two
  harmonics exceeds ``mains_ratio`` of the 20–450 Hz EMG band power (Welch PSD) **and** that
  hum is larger than ``mains_rms`` (5 µV rms). The absolute floor matters at rest: a relaxed
  muscle gives only the amplifier's few µV of noise, so a hum of 2–3 µV rms, harmless once
  the muscle contracts, is a large fraction of the band power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import welch

from myoreach.channels import CHANNEL_NAMES


@dataclass(frozen=True)
class ChannelQuality:
    """Quality of one channel: standard deviation [V], mains power ratio, the flags, and the
    rms of the mains hum [V]."""

    channel: str
    std: float
    mains_ratio: float
    flat: bool
    saturated: bool
    mains: bool
    mains_rms: float = 0.0

    @property
    def ok(self) -> bool:
        """No problem found."""
        return not (self.flat or self.saturated or self.mains)


def check_quality(
    emg: NDArray[np.floating],
    fs: float,
    mains_hz: float,
    clip_level: float = 5e-3,
    flat_std: float = 1e-6,
    saturated_fraction: float = 0.01,
    mains_ratio: float = 0.3,
    mains_rms: float = 5e-6,
) -> list[ChannelQuality]:
    """Check a window ``emg`` (n_samples, n_channels) [V] sampled at ``fs`` [Hz].

    Raises:
        ValueError: not 2-D, fewer than 256 samples, or non-finite values.
    """
    x = np.asarray(emg, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 256:
        raise ValueError(f"expected a window of shape (>=256, n_channels), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("EMG window contains non-finite values")
    nperseg = min(1024, x.shape[0])  # ~2 Hz bins at 2 kHz: 50 and 60 Hz stay apart
    f, pxx = welch(x, fs=fs, nperseg=nperseg, axis=0)
    band = (f >= 20.0) & (f <= 450.0)
    near_mains = np.zeros_like(f, dtype=bool)
    for k in (1, 2, 3):
        near_mains |= np.abs(f - k * mains_hz) <= max(1.0, fs / nperseg)
    p_band = pxx[band].sum(axis=0)
    p_mains = pxx[near_mains & band].sum(axis=0)
    hum_rms = np.sqrt(p_mains * (f[1] - f[0]))  # PSD summed over its bins x bin width
    std = x.std(axis=0)
    at_limit = np.mean(np.abs(x) >= 0.999 * clip_level, axis=0)
    names = (
        CHANNEL_NAMES if x.shape[1] == len(CHANNEL_NAMES) else tuple(map(str, range(x.shape[1])))
    )
    out = []
    for c in range(x.shape[1]):
        ratio = float(p_mains[c] / p_band[c]) if p_band[c] > 0 else 0.0
        flat = bool(std[c] < flat_std)
        out.append(
            ChannelQuality(
                channel=names[c],
                std=float(std[c]),
                mains_ratio=ratio,
                flat=flat,
                saturated=bool(at_limit[c] >= saturated_fraction),
                mains=bool(not flat and ratio > mains_ratio and hum_rms[c] > mains_rms),
                mains_rms=float(hum_rms[c]),
            )
        )
    return out


#: What to do about each problem, in the clinic's words.
ADVICE: dict[str, str] = {
    "flat": "no signal: check that the electrode touches the skin and its cable is plugged in",
    "saturated": "the signal is clipped: re-seat the electrode, or lower the amplifier's gain",
    "mains noise": "mains hum: clean the skin, press the electrode on, keep its cable away "
    "from power cables and check the reference electrode",
}


def quality_summary(report: list[ChannelQuality]) -> str:
    """Markdown: ``all 11 channels OK`` or one line per problem channel (the muscle in
    words, the problem, and what to do about it: :data:`ADVICE`)."""
    bad = [q for q in report if not q.ok]
    if not bad:
        return f"EMG quality: all {len(report)} channels OK"
    lines = ["EMG quality problems:"]
    for q in bad:
        what = [
            n
            for n, v in (("flat", q.flat), ("saturated", q.saturated), ("mains noise", q.mains))
            if v
        ]
        advice = "; ".join(ADVICE[n] for n in what)
        lines.append(f"- **{q.channel.replace('_', ' ')}**: {', '.join(what)} ({advice})")
    return "\n".join(lines)
