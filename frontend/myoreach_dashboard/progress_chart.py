"""Progress over time: a plotly chart of each metric per (path, mode) across sessions.

The numbers are the API's (:func:`myoreach.services.progress.patient_progress`: session means of
the trial metrics, least-squares trend per day). The trend is drawn as the least-squares line,
which passes through the mean point with the API's slope. The patient's clinical scores can
be drawn below, on the same dates.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime, timedelta

import numpy as np
import plotly.graph_objects as go
from plotly.colors import qualitative
from plotly.subplots import make_subplots

from myoreach.services.progress import PROGRESS_METRICS, ProgressOut, ProgressSeries
from myoreach_dashboard.records import ScoreRow

_DAY_S = 86_400.0


def _utc(d: datetime) -> datetime:
    return d.replace(tzinfo=UTC) if d.tzinfo is None else d


def trend_line(series: ProgressSeries, metric: str) -> tuple[list[datetime], list[float]] | None:
    """End points of the least-squares line of ``metric`` over the series' session dates.

    None with fewer than two sessions holding the metric, or when all share one instant (the
    API then fits over the session order, which has no date axis to draw on).
    """
    trend = series.trend[metric]
    pts = [(_utc(p.date), getattr(p, metric)) for p in series.points]
    pts = [(d, v) for d, v in pts if v is not None]
    if trend.slope_per_day is None or len(pts) < 2:
        return None
    t0 = pts[0][0]
    days = np.array([(d - t0).total_seconds() / _DAY_S for d, _ in pts])
    if np.ptp(days) == 0.0:
        return None
    y_mean = float(np.mean([v for _, v in pts]))
    ends = [float(days.min()), float(days.max())]
    ys = [y_mean + trend.slope_per_day * (x - float(days.mean())) for x in ends]
    return [t0 + timedelta(days=x) for x in ends], ys


#: One colour per (path, mode) series: 10 ≥ 4 paths × 2 modes, so no two series share one.
PALETTE: tuple[str, ...] = tuple(qualitative.D3)
#: Colours of the clinical scores' instruments (apart from the sessions' series).
SCORE_PALETTE: tuple[str, ...] = tuple(qualitative.Dark2)
#: Marker of each training mode (a second cue beside the colour).
MODE_SYMBOLS: dict[str, str] = {"open-loop": "circle", "closed-loop": "square"}


def trend_label(series: ProgressSeries, metric: str) -> str | None:
    """The trend of ``metric`` in words: slope per day and whether it improves
    (``"+0.0171/day, improving"``); None without a trend (fewer than two sessions)."""
    trend = series.trend[metric]
    if trend.slope_per_day is None:
        return None
    verdict = {True: "improving", False: "worsening", None: "flat"}[trend.improving]
    return f"{trend.slope_per_day:+.3g}/day, {verdict}"


def shown_metrics(progress: ProgressOut) -> tuple[str, ...]:
    """The metrics with at least one session value, in :data:`PROGRESS_METRICS` order (all
    of them when there is no value at all). An all-empty panel would draw no axes, and as
    the bottom panel of the shared date axis it hid the dates (the dashboard's own sessions
    have no classifier accuracy)."""
    have = [
        m
        for m in PROGRESS_METRICS
        if any(getattr(p, m) is not None for s in progress.series for p in s.points)
    ]
    return tuple(have) or PROGRESS_METRICS


def progress_figure(progress: ProgressOut, scores: Sequence[ScoreRow] = ()) -> go.Figure:
    """One panel per metric with values (:func:`shown_metrics`; the others are named in the
    title); per (path, mode) the session means (markers) and the least-squares trend
    (dashed, its slope and verdict on hover). With ``scores``, a last panel on the same date
    axis holds the clinical scores, one line per instrument, so a change in the robot's
    metrics can be read next to the clinical assessments of the same weeks."""
    metrics = shown_metrics(progress)
    titles = [m.replace("_", " ") for m in metrics]
    if scores:
        titles.append("clinical scores")
    fig = make_subplots(
        rows=len(titles),
        cols=1,
        shared_xaxes=True,
        subplot_titles=titles,
        vertical_spacing=0.05 if len(titles) > 2 else 0.1,
    )
    by_instrument: dict[str, list[ScoreRow]] = {}
    for score in sorted(scores, key=lambda sc: sc.date):
        by_instrument.setdefault(score.instrument, []).append(score)
    for k, (instrument, rows) in enumerate(sorted(by_instrument.items())):
        fig.add_trace(
            go.Scatter(
                x=[datetime(r.date.year, r.date.month, r.date.day, tzinfo=UTC) for r in rows],
                y=[r.value for r in rows],
                mode="markers+lines",
                name=f"{instrument} (score)",
                legendgroup="scores",
                line={"color": SCORE_PALETTE[k % len(SCORE_PALETTE)], "width": 2},
                marker={"symbol": "diamond", "size": 9},
            ),
            row=len(titles),
            col=1,
        )
    for i, s in enumerate(progress.series):
        color = PALETTE[i % len(PALETTE)]
        name = f"{s.path} / {s.mode}"
        in_legend = False
        for row, metric in enumerate(metrics, start=1):
            pts = [(p.date, getattr(p, metric)) for p in s.points if getattr(p, metric) is not None]
            if not pts:
                continue
            fig.add_trace(
                go.Scatter(
                    x=[d for d, _ in pts],
                    y=[v for _, v in pts],
                    mode="markers+lines",
                    name=name,
                    legendgroup=name,
                    showlegend=not in_legend,  # once per series, in its first panel with data
                    line={"color": color, "width": 1},
                    marker={"symbol": MODE_SYMBOLS.get(s.mode, "diamond"), "size": 7},
                ),
                row=row,
                col=1,
            )
            in_legend = True
            line = trend_line(s, metric)
            if line is not None:
                fig.add_trace(
                    go.Scatter(
                        x=line[0],
                        y=line[1],
                        mode="lines",
                        name=f"{name} trend",
                        legendgroup=name,
                        showlegend=False,
                        line={"color": color, "dash": "dash", "width": 2},
                        hovertemplate=f"{name} trend: {trend_label(s, metric)}<extra></extra>",
                    ),
                    row=row,
                    col=1,
                )
    if not progress.series:
        fig.add_annotation(
            text="no sessions with metrics yet",
            xref="paper",
            yref="paper",
            x=0.5,
            y=0.5,
            showarrow=False,
        )
    missing = [m.replace("_", " ") for m in PROGRESS_METRICS if m not in metrics]
    fig.update_layout(
        margin={"l": 40, "r": 10, "t": 60 if missing else 30, "b": 30},
        legend={"orientation": "h", "y": -0.05},
        title={"text": f"no values yet: {', '.join(missing)}", "font": {"size": 11}}
        if missing
        else None,
    )
    return fig
