"""Schemas of a patient's progress over sessions."""

from __future__ import annotations

from pydantic import BaseModel

from myoreach.api.schemas.common import UtcDatetime


class ProgressPoint(BaseModel):
    """Means over the trials of one session (None when no trial had the value)."""

    session_id: int
    date: UtcDatetime
    n_trials: int
    smoothness: float | None
    range_deviation: float | None
    normalized_path_length: float | None
    sparc: float | None
    classifier_accuracy: float | None


class MetricTrend(BaseModel):
    """Least-squares trend of one metric over the sessions.

    ``slope_per_day`` [unit/day] and ``change`` (last − first) are None with fewer than two
    sessions. ``improving`` reads the slope in the metric's good direction (higher is better
    for smoothness, range deviation, SPARC and accuracy; for normalised path length the
    distance to 1 must shrink).
    """

    slope_per_day: float | None
    change: float | None
    improving: bool | None


class ProgressSeries(BaseModel):
    """The sessions of one path in one mode, oldest first, and the trend of each metric."""

    path: str
    mode: str
    points: list[ProgressPoint]
    trend: dict[str, MetricTrend]


class ProgressOut(BaseModel):
    """Progress of a patient: one series per (path, mode)."""

    patient_id: int
    series: list[ProgressSeries]
