"""Speed-profile metrics: speeds, smoothness λs (paper Eq. 16), speed peaks, movement time."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import find_peaks

from myoreach.metrics.validation import as_positions, as_speed, as_times, as_trajectory

#: Speeds below this are rest [m/s] (1 nm/s: far below any sensor's resolution).
STILL_SPEED = 1e-9


def speeds(t: ArrayLike, xy: ArrayLike) -> NDArray[np.float64]:
    """Tangential speed [m/s] of a trajectory, shape (n_samples,).

    Velocity by ``np.gradient`` with the sample times: central differences inside, one-sided
    differences at both ends. ``t`` is (n_samples,) [s], ``xy`` is (n_samples, 2) [m].
    Speeds below :data:`STILL_SPEED` (round-off of the non-uniform gradient weights on a
    point at rest) are returned as exactly 0.
    """
    tt, p = as_trajectory(t, xy)
    v = np.gradient(p, tt, axis=0, edge_order=1)
    speed = np.hypot(v[:, 0], v[:, 1])
    speed[speed < STILL_SPEED] = 0.0
    return speed


def smoothness(t: ArrayLike, xy: ArrayLike) -> float:
    """Smoothness λs = mean speed / max speed (paper Eq. 16), in [0, 1].

    The mean is over the samples. NaN if the trajectory never moves (max speed 0).
    """
    v = speeds(t, xy)
    vmax = float(v.max())
    return float(v.mean() / vmax) if vmax > 0 else float("nan")


def trajectory_length(xy: ArrayLike) -> float:
    """Length of the sampled trajectory [m]: sum of the distances between samples."""
    p = as_positions(xy)
    d = np.diff(p, axis=0)
    return float(np.sum(np.hypot(d[:, 0], d[:, 1])))


def n_speed_peaks(speed: ArrayLike, prominence_fraction: float = 0.05) -> int:
    """Number of local maxima of the speed profile (n_samples,) [m/s].

    A peak counts when its prominence is at least ``prominence_fraction`` of the maximum
    speed (so sampling noise on a plateau is not counted); the end samples are not peaks.
    A smooth single reach has 1; every extra sub-movement adds one.
    """
    v = as_speed(speed)
    if not 0.0 <= prominence_fraction <= 1.0:
        raise ValueError(f"prominence_fraction must be in [0, 1], got {prominence_fraction}")
    vmax = float(v.max())
    if vmax == 0.0:
        return 0
    peaks, _ = find_peaks(v, prominence=prominence_fraction * vmax)
    return int(peaks.size)


def movement_time(t: ArrayLike, speed: ArrayLike, threshold_fraction: float = 0.05) -> float:
    """Time [s] from the first to the last sample whose speed exceeds a threshold.

    The threshold is ``threshold_fraction`` of the peak speed. 0 if the trajectory never moves.
    ``t`` is (n_samples,) [s], ``speed`` (n_samples,) [m/s].
    """
    tt = as_times(t)
    v = as_speed(speed)
    if tt.shape != v.shape:
        raise ValueError(f"{tt.shape[0]} times but {v.shape[0]} speeds")
    if not 0.0 <= threshold_fraction < 1.0:
        raise ValueError(f"threshold_fraction must be in [0, 1), got {threshold_fraction}")
    vmax = float(v.max())
    if vmax == 0.0:
        return 0.0
    moving = np.nonzero(v > threshold_fraction * vmax)[0]
    return float(tt[moving[-1]] - tt[moving[0]])
