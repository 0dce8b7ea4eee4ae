"""Accuracy against the standard path: range deviation λd (Eq. 17–18), path length λl (Eq. 19)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from myoreach.metrics.kinematics import trajectory_length
from myoreach.metrics.validation import as_positions
from myoreach.tasks import TaskPath


def range_error(xy: ArrayLike, path: TaskPath) -> float:
    """Rx = (1/L)·sqrt(Σ Δs_k² / (N − 1)) (paper Eq. 18), dimensionless.

    Δs_k [m] is the distance from sample k of ``xy`` (N, 2) [m] to the nearest point of the
    path; L [m] is the path length.
    """
    p = as_positions(xy)
    ds = path.distance(p)
    return float(np.sqrt(np.sum(ds * ds) / (p.shape[0] - 1)) / path.length)


def range_deviation(xy: ArrayLike, path: TaskPath) -> float:
    """Range deviation λd = 1 / (1 + Rx) (paper Eq. 17), in (0, 1]; 1 = on the path."""
    return 1.0 / (1.0 + range_error(xy, path))


def normalized_path_length(xy: ArrayLike, path: TaskPath) -> float:
    """λl = L_r / L (paper Eq. 19): trajectory length over path length; 1 = same length."""
    return trajectory_length(xy) / path.length
