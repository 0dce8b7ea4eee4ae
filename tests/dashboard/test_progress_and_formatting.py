"""Progress chart (trend line vs. hand-computed least squares) and the markdown renderings."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from myoreach.services.progress import ProgressOut, ProgressPoint, ProgressSeries, metric_trend
from myoreach_dashboard.formatting import (
    metrics_comparison,
    patients_table,
    probabilities_bar,
)
from myoreach_dashboard.progress_chart import progress_figure, trend_line
from myoreach_dashboard.records import PatientSummary, TrialRow

T0 = datetime(2026, 3, 1, tzinfo=UTC)
DAYS = [0.0, 2.0, 7.0]
SMOOTH = [0.50, 0.58, 0.71]


def _series() -> ProgressSeries:
    dates = [T0 + timedelta(days=d) for d in DAYS]
    points = [
        ProgressPoint(
            session_id=i + 1,
            date=d,
            n_trials=1,
            smoothness=v,
            range_deviation=None,
            normalized_path_length=None,
            sparc=None,
            classifier_accuracy=None,
        )
        for i, (d, v) in enumerate(zip(dates, SMOOTH, strict=True))
    ]
    names = ("smoothness", "range_deviation", "normalized_path_length", "sparc")
    trend = {
        m: metric_trend(m, dates, [getattr(p, m) for p in points])
        for m in (*names, "classifier_accuracy")
    }
    return ProgressSeries(path="circle", mode="open-loop", points=points, trend=trend)


def test_trend_line_is_the_least_squares_line() -> None:
    slope, intercept = np.polyfit(DAYS, SMOOTH, 1)  # independent fit
    line = trend_line(_series(), "smoothness")
    assert line is not None
    dates, ys = line
    assert dates == [T0, T0 + timedelta(days=7)]
    assert ys == pytest.approx([intercept, intercept + 7 * slope], abs=1e-12)
    assert trend_line(_series(), "sparc") is None  # no values


def test_progress_figure_has_points_and_trend_per_series() -> None:
    fig = progress_figure(ProgressOut(patient_id=1, series=[_series()]))
    names = [t.name for t in fig.data]
    assert names == ["circle / open-loop", "circle / open-loop trend"]
    assert list(fig.data[0].y) == SMOOTH
    empty = progress_figure(ProgressOut(patient_id=1, series=[]))
    assert len(empty.data) == 0


def test_patients_table_and_probabilities() -> None:
    rows = [PatientSummary(1, "P-1", 60, "female", "left", "stroke", 2)]
    table = patients_table(rows)
    assert "| P-1 | 60 | female | left | stroke | 2 |" in table
    assert patients_table([]) == "_No patients match._"
    bars = probabilities_bar(np.array([0.1, 0.0, 0.0, 0.9, 0, 0, 0, 0, 0]), intent=3)
    assert "| **3 right** | 0.90 | █████████ |" in bars
    assert "| 0 rest | 0.10 | █ |" in bars


def test_metrics_comparison_uses_same_path_and_mode_only() -> None:
    def row(path: str, mode: str, s: float) -> TrialRow:
        m = {"smoothness": s, "range_deviation": 0.9, "normalized_path_length": 1.0, "sparc": -2}
        return TrialRow(1, 0, path, mode, None, "completed", m)

    prev = [
        row("circle", "open-loop", 0.4),
        row("circle", "open-loop", 0.6),
        row("sine1", "open-loop", 0.0),
    ]
    text = metrics_comparison(
        {"smoothness": 0.7, "range_deviation": 0.95, "normalized_path_length": 1.1, "sparc": -1.5},
        prev,
        "circle",
        "open-loop",
    )
    assert "Previous mean (n=2)" in text
    assert "| Smoothness (λs) | 0.700 | 0.500 | higher is better |" in text
    assert "| Path length ratio (λl) | 1.100 | 1.000 | closest to 1 is best |" in text


def test_the_patient_page_dates_its_passes_and_explains_the_metric_heads() -> None:
    from datetime import UTC, datetime

    from myoreach_dashboard.formatting import patient_page
    from myoreach_dashboard.records import PatientDetail

    m = {"smoothness": 0.61, "range_deviation": 0.9, "normalized_path_length": 1.2, "sparc": -3}
    when = datetime(2026, 3, 2, 9, 30, tzinfo=UTC)
    detail = PatientDetail(
        PatientSummary(1, "P-1", 60, "female", "left", "stroke", 1), None, None, "", (),
        (TrialRow(7, 0, "sine1", "closed-loop", when, "completed", m),
         TrialRow(7, 1, "sine1", "closed-loop", when, "completed", m, 0.35, 1.1)),
    )  # fmt: skip
    page = patient_page(detail)
    # a pass stored before the assistance was kept ran the published 0 % and ×1.00
    assert ("| 2026-03-02 | 7 | 1 | Wave, two periods | closed-loop | completed | 0 % | ×1.00 "
            "| 0.610 |") in page
    assert "| 7 | 2 | Wave, two periods | closed-loop | completed | 35 % | ×1.10 | 0.610 |" in page
    assert "λd: staying on the path (higher is better)" in page
    assert "λl: path length ratio (closest to 1 is best)" in page


def test_the_patient_page_lists_sessions_with_duration_status_plan_and_notes() -> None:
    from datetime import UTC, datetime, timedelta

    from myoreach_dashboard.formatting import patient_page
    from myoreach_dashboard.records import PatientDetail, SessionRow

    t0 = datetime(2026, 3, 2, 9, 30, tzinfo=UTC)
    estop = "emergency_stopped"
    sessions = (
        SessionRow(7, t0, "circle", "closed-loop", "completed", 187.4, 3, 3, 2, "Tired | sore\nok"),
        SessionRow(8, t0 + timedelta(2), "sine1", "open-loop", estop, 42.0, 0, 2, None, ""),
        SessionRow(9, None, "co-ptp", "open-loop", "planned", None, 0, 1, None, "x" * 80),
    )
    summary = PatientSummary(1, "P-1", 60, "female", "left", "stroke", 3)
    page = patient_page(PatientDetail(summary, None, None, "", (), (), sessions))
    rows = [line for line in page.splitlines() if line.startswith("| ") and "Session" not in line]
    # newest first; 187.4 s is 3 min 07 s; a "|" in the notes cannot break the table
    assert rows[0].split(" | ")[1:] == [
        "9", "Centre out to points and back", "open-loop", "planned", "–", "0 of 1", "–",
        f"{'x' * 60}… |",
    ]  # fmt: skip
    assert rows[1].split(" | ") == [
        "| 2026-03-04 09:30", "8", "Wave, two periods", "open-loop", "emergency stopped", "42 s",
        "0 of 2", "–", "– |",
    ]  # fmt: skip
    assert rows[2].split(" | ") == [
        "| 2026-03-02 09:30", "7", "Circle", "closed-loop", "completed", "3 min 07 s", "3 of 3",
        "plan 2", "Tired / sore ok |",
    ]  # fmt: skip


def test_the_assistance_line_gives_each_pass_and_why_it_changed():
    from myoreach_dashboard.session_panel import assistance_lines

    assert assistance_lines(False, {}) == ""
    text = assistance_lines(True, {
        0: (1.0, 1.0, ""),
        1: (0.835, 1.1, "error 4.5 mm <= 5 mm: guidance 1.00 -> 0.83, speed 1.00 -> 1.10"),
    })  # fmt: skip
    assert text.splitlines() == [
        "**Assistance** (adapts to the patient):  ",
        "pass 1: guidance 100 %, speed ×1.00  ",
        "pass 2: guidance 84 %, speed ×1.10 (error 4.5 mm <= 5 mm)",
    ]


def test_todays_plan_line_names_the_plans_assistance():
    from datetime import date

    from myoreach.services.plans import Prescription
    from myoreach_dashboard.session_panel import plan_line

    rx = Prescription(plan_id=1, day=date(2026, 12, 23), mode="closed-loop", path="circle",
                      passes=3, week_index=0, sessions_done_this_week=0,
                      sessions_planned_this_week=3, sessions_done_today=0)  # fmt: skip
    assert plan_line(rx) == ("Today's plan: **Circle**, patient moves with the robot (closed "
                             "loop), 3 passes (session 1 of 3 this week)")  # fmt: skip
    adaptive = Prescription(**{**rx.__dict__, "assistance": {"adaptive": True, "guidance": 0.6}})
    assert plan_line(adaptive).endswith(
        "; assistance: adapts to the patient, from 60 % path guidance, speed ×1.00 "
        "(guidance 0-100 %, speed ×0.50-1.50, target 5 mm)"
    )
