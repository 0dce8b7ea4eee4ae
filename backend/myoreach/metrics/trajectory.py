"""All metrics of one trajectory against its standard path, in one record."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from myoreach.metrics.filtering import lowpass_positions
from myoreach.metrics.kinematics import movement_time, n_speed_peaks, speeds, trajectory_length
from myoreach.metrics.sparc import is_uniform, resample_uniform, sparc
from myoreach.metrics.validation import as_trajectory
from myoreach.tasks import TaskPath


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Metrics of one trajectory (paper Eq. 16–19 and beyond).

    Attributes:
        path: name of the standard path.
        n_samples: number of samples.
        duration: last time − first time [s].
        smoothness: λs = mean / max speed (Eq. 16); NaN if the trajectory never moves.
        range_error: Rx (Eq. 18), dimensionless.
        range_deviation: λd = 1 / (1 + Rx) (Eq. 17).
        normalized_path_length: λl = L_r / L (Eq. 19).
        trajectory_length: L_r [m].
        rms_distance: sqrt(mean Δs²) [m], distance to the path.
        max_distance: max Δs [m].
        sparc: spectral arc length of the speed (negative, 0 = smooth); NaN if never moving.
        n_speed_peaks: local maxima of speed (prominence ≥ 5 % of the peak).
        movement_time: time the speed is above 5 % of its peak, first to last [s].
        mean_speed: [m/s].
        max_speed: [m/s].
    """

    path: str
    n_samples: int
    duration: float
    smoothness: float
    range_error: float
    range_deviation: float
    normalized_path_length: float
    trajectory_length: float
    rms_distance: float
    max_distance: float
    sparc: float
    n_speed_peaks: int
    movement_time: float
    mean_speed: float
    max_speed: float

    def as_dict(self) -> dict[str, float | int | str | None]:
        """Plain dict for JSON; undefined (NaN) values become None."""
        out: dict[str, float | int | str | None] = {}
        for k, v in asdict(self).items():
            out[k] = None if isinstance(v, float) and math.isnan(v) else v
        return out


def compute_metrics(
    t: ArrayLike,
    xy: ArrayLike,
    path: TaskPath,
    speed_threshold: float = 0.05,
    lowpass_hz: float | None = None,
) -> TrajectoryMetrics:
    """Compute every metric of the trajectory ``xy`` (n_samples, 2) [m] at times ``t`` [s].

    SPARC needs uniform sampling: a non-uniform speed profile is first resampled linearly at
    1 / median interval. ``speed_threshold`` is the fraction of peak speed for movement time.
    With ``lowpass_hz`` [Hz], the speed metrics (λs, SPARC, peaks, movement time, speeds) use
    zero-phase low-passed positions (:func:`lowpass_positions`); the path metrics (Rx, λd,
    λl) always use the raw samples, as the paper does. Default: no filtering (the paper's way).

    Raises:
        ValueError: bad shapes, non-finite values, fewer than 3 samples, ``t`` not strictly
            increasing, or a bad ``lowpass_hz``.
    """
    tt, p = as_trajectory(t, xy)
    v = speeds(tt, p if lowpass_hz is None else lowpass_positions(tt, p, lowpass_hz))
    vmax = float(v.max())
    ds = path.distance(p)
    n = p.shape[0]
    rx = float(np.sqrt(np.sum(ds * ds) / (n - 1)) / path.length)
    lr = trajectory_length(p)
    if vmax > 0:
        if is_uniform(tt):
            fs = float((n - 1) / (tt[-1] - tt[0]))
            v_u = v
        else:
            _, v_u, fs = resample_uniform(tt, v)
        sp = sparc(v_u, fs)
        lam_s = float(v.mean() / vmax)
    else:
        sp = lam_s = float("nan")
    return TrajectoryMetrics(
        path=path.name,
        n_samples=n,
        duration=float(tt[-1] - tt[0]),
        smoothness=lam_s,
        range_error=rx,
        range_deviation=1.0 / (1.0 + rx),
        normalized_path_length=lr / path.length,
        trajectory_length=lr,
        rms_distance=float(np.sqrt(np.mean(ds * ds))),
        max_distance=float(ds.max()),
        sparc=sp,
        n_speed_peaks=n_speed_peaks(v),
        movement_time=movement_time(tt, v, speed_threshold),
        mean_speed=float(v.mean()),
        max_speed=vmax,
    )
