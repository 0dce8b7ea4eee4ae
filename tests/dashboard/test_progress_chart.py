"""The progress view (issue 8 item 6): every metric per path and mode, each with its trend."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np

from myoreach.services.progress import (
    PROGRESS_METRICS,
    ProgressOut,
    ProgressPoint,
    ProgressSeries,
    metric_trend,
)
from myoreach.tasks import PATH_NAMES
from myoreach_dashboard.progress_chart import progress_figure, trend_label
from myoreach_dashboard.runner import MODES

T0 = datetime(2026, 3, 1, tzinfo=UTC)
DAYS = (0.0, 3.0, 10.0)


def _series(path: str, mode: str, values: dict[str, list[float | None]]) -> ProgressSeries:
    dates = [T0 + timedelta(days=d) for d in DAYS]
    points = [
        ProgressPoint(
            session_id=k + 1,
            date=d,
            n_trials=2,
            **{m: values.get(m, [None] * len(DAYS))[k] for m in PROGRESS_METRICS},
        )
        for k, d in enumerate(dates)
    ]
    trend = {m: metric_trend(m, dates, [getattr(p, m) for p in points]) for m in PROGRESS_METRICS}
    return ProgressSeries(path=path, mode=mode, points=points, trend=trend)


ALL = {
    "smoothness": [0.40, 0.45, 0.60],
    "range_deviation": [0.80, 0.78, 0.70],
    "normalized_path_length": [1.30, 1.20, 1.05],
    "sparc": [-3.0, -2.5, -2.0],
    "classifier_accuracy": [0.85, 0.90, 0.93],
}


def test_every_metric_of_every_path_and_mode_has_points_and_a_trend() -> None:
    series = [_series(p, m, ALL) for p in PATH_NAMES for m in MODES]
    fig = progress_figure(ProgressOut(patient_id=1, series=series))
    for s in series:
        name = f"{s.path} / {s.mode}"
        points = [t for t in fig.data if t.name == name]
        trends = [t for t in fig.data if t.name == f"{name} trend"]
        assert len(points) == len(trends) == len(PROGRESS_METRICS) == 5, name
        # one panel per metric, in order: the i-th panel is y, y2, y3...
        assert [t.yaxis for t in points] == ["y", *(f"y{i}" for i in range(2, 6))]
        assert [list(t.y) for t in points] == [ALL[m] for m in PROGRESS_METRICS]
        assert sum(bool(t.showlegend) for t in points) == 1
    colors = {t.line.color for t in fig.data if not t.name.endswith("trend")}
    assert len(colors) == len(PATH_NAMES) * len(MODES) == 8  # no two series share a colour
    symbols = {t.name.split(" / ")[1]: t.marker.symbol for t in fig.data if t.marker.symbol}
    assert symbols == {"open-loop": "circle", "closed-loop": "square"}


def test_trend_hover_gives_the_least_squares_slope_and_verdict() -> None:
    s = _series("circle", "closed-loop", ALL)
    slope = np.polyfit(DAYS, ALL["smoothness"], 1)[0]  # independent fit [1/day]
    assert trend_label(s, "smoothness") == f"{slope:+.3g}/day, improving"
    assert trend_label(s, "range_deviation").endswith("worsening")  # falls: worse
    assert trend_label(s, "normalized_path_length").endswith("improving")  # nears 1
    fig = progress_figure(ProgressOut(patient_id=1, series=[s]))
    (smooth_trend,) = [t for t in fig.data if t.name.endswith("trend") and t.yaxis == "y"]
    assert f"{slope:+.3g}/day, improving" in smooth_trend.hovertemplate


def test_a_series_without_the_first_metric_is_still_in_the_legend() -> None:
    only_rd = _series("sine1", "open-loop", {"range_deviation": [0.7, None, 0.9]})
    one = _series("sine2", "open-loop", {"smoothness": [None, 0.5, None]})
    fig = progress_figure(ProgressOut(patient_id=1, series=[only_rd, one]))
    shown = [t.name for t in fig.data if t.showlegend]
    assert shown == ["sine1 / open-loop", "sine2 / open-loop"]
    assert trend_label(one, "smoothness") is None  # one session: no trend, none drawn
    assert "sine2 / open-loop trend" not in [t.name for t in fig.data]
    assert "sine1 / open-loop trend" in [t.name for t in fig.data]


def test_empty_progress_says_so() -> None:
    fig = progress_figure(ProgressOut(patient_id=1, series=[]))
    assert len(fig.data) == 0
    assert [a.text for a in fig.layout.annotations][-1] == "no sessions with metrics yet"


def test_a_metric_without_values_gets_no_panel_so_the_dates_show() -> None:
    """The dashboard's own sessions have no classifier accuracy: an empty bottom panel drew
    no axis and hid the shared date axis; it is left out and named in the title."""
    four = {m: v for m, v in ALL.items() if m != "classifier_accuracy"}
    fig = progress_figure(ProgressOut(patient_id=1, series=[_series("circle", "open-loop", four)]))
    titles = [a.text for a in fig.layout.annotations]
    assert titles == ["smoothness", "range deviation", "normalized path length", "sparc"]
    assert fig.layout.title.text == "no values yet: classifier accuracy"
    bottom = [t for t in fig.data if t.xaxis == "x4"]  # the panel that carries the dates
    assert [t.name for t in bottom] == ["circle / open-loop", "circle / open-loop trend"]
    full = progress_figure(ProgressOut(patient_id=1, series=[_series("circle", "open-loop", ALL)]))
    assert full.layout.title.text is None and len(full.layout.annotations) == 5


def test_clinical_scores_are_charted_below_the_metrics_on_the_same_dates() -> None:
    from datetime import date

    from myoreach_dashboard.records import ScoreRow

    s = _series("circle", "closed-loop", ALL)
    scores = [ScoreRow("FMA-UE", 38.0, date(2026, 3, 11)), ScoreRow("MAS", 2.0, date(2026, 3, 1)),
              ScoreRow("FMA-UE", 31.0, date(2026, 3, 1))]  # fmt: skip
    fig = progress_figure(ProgressOut(patient_id=1, series=[s]), scores)
    fma, mas = (next(t for t in fig.data if t.name == f"{i} (score)") for i in ("FMA-UE", "MAS"))
    # the sixth panel, under the five metrics, sharing their date axis; oldest first
    assert fma.yaxis == mas.yaxis == "y6" and fig.layout.xaxis.matches == "x6"
    assert list(fma.y) == [31.0, 38.0] and list(mas.y) == [2.0]
    assert [d.date() for d in fma.x] == [date(2026, 3, 1), date(2026, 3, 11)]
    assert fig.layout.annotations[-1].text == "clinical scores"
    # without scores there is no such panel
    plain = progress_figure(ProgressOut(patient_id=1, series=[s]))
    assert not any(t.name.endswith("(score)") for t in plain.data)
    assert "clinical scores" not in [a.text for a in plain.layout.annotations]
