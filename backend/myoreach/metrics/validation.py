"""Input checks shared by the trajectory metrics: shapes, finite values, increasing time."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Fewest samples a trajectory must have for the metrics.
MIN_SAMPLES = 3


def as_positions(xy: ArrayLike, min_samples: int = MIN_SAMPLES) -> NDArray[np.float64]:
    """``xy`` as a float array of shape (n_samples, 2) [m], checked.

    Raises:
        ValueError: wrong shape, non-finite values or fewer than ``min_samples`` samples.
    """
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions must have shape (n_samples, 2), got {p.shape}")
    if p.shape[0] < min_samples:
        raise ValueError(f"need at least {min_samples} samples, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        bad = int(np.nonzero(~np.all(np.isfinite(p), axis=1))[0][0])
        raise ValueError(f"positions must be finite; sample {bad} is {p[bad].tolist()}")
    return p


def as_times(t: ArrayLike, min_samples: int = MIN_SAMPLES) -> NDArray[np.float64]:
    """``t`` as a float array of shape (n_samples,) [s], finite and strictly increasing.

    Raises:
        ValueError: wrong shape, non-finite, too few samples or not strictly increasing.
    """
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim != 1:
        raise ValueError(f"times must have shape (n_samples,), got {tt.shape}")
    if tt.shape[0] < min_samples:
        raise ValueError(f"need at least {min_samples} samples, got {tt.shape[0]}")
    if not np.all(np.isfinite(tt)):
        raise ValueError("times must be finite")
    dt = np.diff(tt)
    if np.any(dt <= 0):
        i = int(np.nonzero(dt <= 0)[0][0])
        raise ValueError(
            f"times must be strictly increasing; t[{i + 1}] = {tt[i + 1]} after t[{i}] = {tt[i]}"
        )
    return tt


def as_trajectory(
    t: ArrayLike, xy: ArrayLike, min_samples: int = MIN_SAMPLES
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Checked times (n,) [s] and positions (n, 2) [m] of one trajectory."""
    tt = as_times(t, min_samples)
    p = as_positions(xy, min_samples)
    if tt.shape[0] != p.shape[0]:
        raise ValueError(f"{tt.shape[0]} times but {p.shape[0]} positions")
    return tt, p


def as_speed(speed: ArrayLike, min_samples: int = MIN_SAMPLES) -> NDArray[np.float64]:
    """A speed profile (n_samples,) [m/s], finite and non-negative, checked."""
    v = np.asarray(speed, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"speed must have shape (n_samples,), got {v.shape}")
    if v.shape[0] < min_samples:
        raise ValueError(f"need at least {min_samples} samples, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ValueError("speed must be finite")
    if np.any(v < 0):
        raise ValueError("speed must be non-negative")
    return v
