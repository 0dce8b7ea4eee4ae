"""A patient's progress: per (path, mode), session means of the trial metrics and trends.

The one computation behind the API's ``/patients/{id}/progress`` (and its chart) and the
dashboard's progress charts. Dates are UTC.
"""

from __future__ import annotations

import io
from collections import defaultdict
from datetime import UTC, datetime

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from pydantic import BaseModel
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.services.sessions import completed_filter
from myoreach.storage import TrainingSession, Trial, TrialMetrics

#: Metrics of the progress view, and whether a larger value is better.
PROGRESS_METRICS: tuple[str, ...] = (
    "smoothness",
    "range_deviation",
    "normalized_path_length",
    "sparc",
    "classifier_accuracy",
)
_SECONDS_PER_DAY = 86_400.0
_FLAT_TOL = 1e-9


class ProgressPoint(BaseModel):
    """Means over the trials of one session (None when no trial had the value)."""

    session_id: int
    date: datetime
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


def _utc(value: datetime) -> datetime:
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value


def metric_trend(name: str, dates: list[datetime], values: list[float | None]) -> MetricTrend:
    """Least-squares slope per day of ``values`` over ``dates`` (None values skipped)."""
    pairs = [(d, v) for d, v in zip(dates, values, strict=True) if v is not None]
    if len(pairs) < 2:
        return MetricTrend(slope_per_day=None, change=None, improving=None)
    t0 = _utc(pairs[0][0])
    days = np.array([(_utc(d) - t0).total_seconds() / _SECONDS_PER_DAY for d, _ in pairs])
    y = np.array([v for _, v in pairs], dtype=float)
    if np.ptp(days) == 0.0:
        # All on the same instant: no time axis; use the session order instead.
        days = np.arange(len(y), dtype=float)
    slope = float(np.polyfit(days, y, 1)[0])
    # A change over the whole span below rounding noise counts as flat (no direction).
    span = float(np.ptp(days))
    tol = _FLAT_TOL * max(1.0, float(np.max(np.abs(y))))
    if name == "normalized_path_length":
        dist_slope = float(np.polyfit(days, np.abs(y - 1.0), 1)[0])
        improving = None if abs(dist_slope) * span <= tol else dist_slope < 0
    else:
        improving = None if abs(slope) * span <= tol else slope > 0
    return MetricTrend(slope_per_day=slope, change=float(y[-1] - y[0]), improving=improving)


def patient_progress(db: Session, patient_id: int) -> ProgressOut:
    """Session means of the trial metrics of ``patient_id``, grouped by (path, mode).

    Only completed passes enter the means (:func:`myoreach.services.sessions.
    completed_filter`): a stopped or interrupted pass says nothing about the patient's
    movement, and would show a false decline."""
    when = func.coalesce(TrainingSession.started_at, TrainingSession.created_at)
    rows = db.execute(
        select(
            TrainingSession.id,
            TrainingSession.path,
            TrainingSession.mode,
            when,
            func.count(TrialMetrics.id),
            *(func.avg(getattr(TrialMetrics, m)) for m in PROGRESS_METRICS),
        )
        .join(Trial, Trial.session_id == TrainingSession.id)
        .join(TrialMetrics, TrialMetrics.trial_id == Trial.id)
        .where(TrainingSession.patient_id == patient_id, completed_filter())
        .group_by(TrainingSession.id, TrainingSession.path, TrainingSession.mode, when)
        .order_by(when, TrainingSession.id)
    ).all()
    groups: dict[tuple[str, str], list[ProgressPoint]] = defaultdict(list)
    for sid, path, mode, at, n, *means in rows:
        values = {
            m: (None if v is None else float(v))
            for m, v in zip(PROGRESS_METRICS, means, strict=True)
        }
        groups[(path, mode)].append(
            ProgressPoint(session_id=sid, date=at, n_trials=int(n), **values)
        )
    series = []
    for (path, mode), points in sorted(groups.items()):
        dates = [p.date for p in points]
        trend = {
            m: metric_trend(m, dates, [getattr(p, m) for p in points]) for m in PROGRESS_METRICS
        }
        series.append(ProgressSeries(path=path, mode=mode, points=points, trend=trend))
    return ProgressOut(patient_id=patient_id, series=series)


def progress_png(progress: ProgressOut) -> bytes:
    """A PNG chart of ``progress``: one panel per metric, one line per (path, mode)."""
    fig = Figure(figsize=(8.0, 10.0), dpi=80)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(PROGRESS_METRICS), 1, sharex=True)
    for ax, metric in zip(axes, PROGRESS_METRICS, strict=True):
        for s in progress.series:
            pts = [(p.date, getattr(p, metric)) for p in s.points if getattr(p, metric) is not None]
            if pts:
                ax.plot(
                    [d for d, _ in pts],
                    [v for _, v in pts],
                    marker="o",
                    label=f"{s.path} / {s.mode}",
                )
        ax.set_ylabel(metric.replace("_", " "), fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Progress of patient {progress.patient_id}")
    if progress.series:
        axes[0].legend(fontsize=7, loc="best")
    else:
        axes[0].text(
            0.5, 0.5, "no sessions with metrics yet", ha="center", transform=axes[0].transAxes
        )
    axes[-1].set_xlabel("session date")
    fig.autofmt_xdate()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
