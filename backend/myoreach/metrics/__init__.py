"""Trajectory metrics: the paper's smoothness, range deviation and normalised path length
(Eq. 16–19), plus SPARC, speed peaks and movement time."""

from myoreach.metrics.filtering import lowpass_positions
from myoreach.metrics.kinematics import (
    movement_time,
    n_speed_peaks,
    smoothness,
    speeds,
    trajectory_length,
)
from myoreach.metrics.path_accuracy import normalized_path_length, range_deviation, range_error
from myoreach.metrics.segments import reach_metrics, segment_metrics
from myoreach.metrics.sparc import resample_uniform, sparc
from myoreach.metrics.trajectory import TrajectoryMetrics, compute_metrics

__all__ = [
    "TrajectoryMetrics",
    "compute_metrics",
    "lowpass_positions",
    "movement_time",
    "n_speed_peaks",
    "normalized_path_length",
    "range_deviation",
    "range_error",
    "reach_metrics",
    "resample_uniform",
    "segment_metrics",
    "smoothness",
    "sparc",
    "speeds",
    "trajectory_length",
]
