"""Printable PDF reports (reportlab): one session, or one patient over a period.

A report is what a therapist hands to a physician or files in the patient's record, so it
speaks the clinic's language: every metric under its plain name (:mod:`myoreach.metrics.
guide`) with its paper symbol, which way is better and the paper's value for the same mode and
path. It names the patient by code only, like the database.

- **Session** (:func:`session_report_pdf`): patient code, date, duration, path, mode, status,
  the clinician's notes, the assistance (path guidance and speed, each pass's and why it
  changed); each pass with its status and metrics next to the paper's values and the session
  mean of the completed passes; the hand's trajectories drawn over the path.
- **Patient** (:func:`patient_report_pdf`): patient code and demographics, the treatment
  plans of the period with their adherence week by week (:mod:`myoreach.services.plans`),
  the sessions of the period with their completed-pass means and notes, the progress charts
  of the period with their trends (:mod:`myoreach.services.progress`), clinical scores and
  the patient's notes.

Like an export, every report is written to the audit log (action ``report``). The PDF is
built in memory (a session of 20 passes is a few hundred kB).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, date, datetime
from functools import cache
from pathlib import Path
from typing import Any, Final

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import mm
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.pdfgen.canvas import Canvas
from reportlab.platypus import (
    Flowable,
    Image,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)
from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from myoreach.metrics.guide import (
    GUIDES,
    MODE_NAMES,
    PAPER_METRICS,
    PATH_TITLES,
    paper_reference,
)
from myoreach.services.audit import record_audit
from myoreach.services.errors import RuleError
from myoreach.services.plans import adherence, plans_of, utc_today
from myoreach.services.progress import (
    ProgressOut,
    ProgressSeries,
    metric_trend,
    patient_progress,
)
from myoreach.services.sessions import session_assistance
from myoreach.storage import ClinicalScore, Patient, RobotSample, TrainingSession, Trial
from myoreach.tasks import PATH_NAMES, get_path
from myoreach.tasks.assistance import PAPER_ASSISTANCE, describe, stored_pass

#: Metrics of the per-pass table, in order.
PASS_METRICS: Final[tuple[str, ...]] = (*PAPER_METRICS, "sparc", "n_speed_peaks", "movement_time")
#: Metrics of the sessions table of a patient report.
SESSION_METRICS: Final[tuple[str, ...]] = PAPER_METRICS
#: The PDF's media type.
PDF_MEDIA_TYPE: Final[str] = "application/pdf"

_FONT = "MyoReachSans"
_FONT_BOLD = "MyoReachSans-Bold"
_PAGE_W, _PAGE_H = A4
_MARGIN = 18 * mm
_WIDTH = _PAGE_W - 2 * _MARGIN
_GRID = colors.HexColor("#b0b7bf")
_HEAD = colors.HexColor("#e6ebf0")


class ReportError(RuleError):
    """A report that cannot be made (no such session or patient, a bad period); nothing was
    written, not even an audit entry."""


@dataclass(frozen=True)
class Period:
    """Dates of a patient report, both included (UTC); ``None``: open."""

    start: date | None = None
    end: date | None = None

    def __post_init__(self) -> None:
        if self.start is not None and self.end is not None and self.start > self.end:
            raise ReportError(
                "invalid", f"the period starts ({self.start}) after it ends ({self.end})"
            )

    def holds(self, when: datetime) -> bool:
        """Whether ``when`` (UTC) falls in the period."""
        day = _utc(when).date()
        return (self.start is None or day >= self.start) and (self.end is None or day <= self.end)

    def text(self) -> str:
        """``2026-01-01 to 2026-01-31``, ``from 2026-01-01``, ``until ...`` or ``all dates``."""
        if self.start and self.end:
            return f"{self.start} to {self.end}"
        if self.start:
            return f"from {self.start}"
        if self.end:
            return f"until {self.end}"
        return "all dates"


def _utc(value: datetime) -> datetime:
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


@cache
def _fonts() -> None:
    """Register DejaVu Sans (shipped with matplotlib): it has the Greek of λs, λd, λl."""
    ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    pdfmetrics.registerFont(TTFont(_FONT, str(ttf / "DejaVuSans.ttf")))
    pdfmetrics.registerFont(TTFont(_FONT_BOLD, str(ttf / "DejaVuSans-Bold.ttf")))


@cache
def _styles() -> dict[str, ParagraphStyle]:
    _fonts()
    base = getSampleStyleSheet()
    body = ParagraphStyle(
        "body", parent=base["BodyText"], fontName=_FONT, fontSize=9.5, leading=12.5
    )
    return {
        "title": ParagraphStyle(
            "title",
            parent=base["Title"],
            fontName=_FONT_BOLD,
            fontSize=17,
            alignment=0,
            spaceAfter=4,
        ),
        "h2": ParagraphStyle(
            "h2",
            parent=base["Heading2"],
            fontName=_FONT_BOLD,
            fontSize=12,
            spaceBefore=10,
            spaceAfter=4,
        ),
        "body": body,
        "small": ParagraphStyle(
            "small", parent=body, fontSize=8, leading=10, textColor=colors.HexColor("#444444")
        ),
        "cell": ParagraphStyle("cell", parent=body, fontSize=8.5, leading=10.5),
    }


def _p(text: str, style: str = "body") -> Paragraph:
    return Paragraph(text, _styles()[style])


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _multiline(text: str) -> str:
    """``text`` escaped for a paragraph, its line breaks kept."""
    return _esc(text.strip()).replace("\n", "<br/>")


def _table(rows: list[list[Any]], widths: Sequence[float] | None = None) -> Table:
    """A table with a shaded header row; string cells wrap."""
    cells = [[_p(_esc(c), "cell") if isinstance(c, str) else c for c in row] for row in rows]
    t = Table(cells, colWidths=widths, repeatRows=1, hAlign="LEFT")
    t.setStyle(
        TableStyle(
            [
                ("GRID", (0, 0), (-1, -1), 0.4, _GRID),
                ("BACKGROUND", (0, 0), (-1, 0), _HEAD),
                ("VALIGN", (0, 0), (-1, -1), "TOP"),
                ("TOPPADDING", (0, 0), (-1, -1), 2),
                ("BOTTOMPADDING", (0, 0), (-1, -1), 2),
                ("LEFTPADDING", (0, 0), (-1, -1), 3),
                ("RIGHTPADDING", (0, 0), (-1, -1), 3),
            ]
        )
    )
    return t


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    FigureCanvasAgg(fig).print_png(buf)
    return buf.getvalue()


def _image(png: bytes, width: float) -> Image:
    img = Image(io.BytesIO(png))
    img.drawHeight = width * img.imageHeight / img.imageWidth
    img.drawWidth = width
    return img


def _duration(start: datetime | None, end: datetime | None) -> str:
    if start is None or end is None:
        return "–"
    seconds = max(0.0, (_utc(end) - _utc(start)).total_seconds())
    minutes, sec = divmod(round(seconds), 60)
    return f"{minutes} min {sec:02d} s"


def _when(value: datetime | None) -> str:
    return "–" if value is None else _utc(value).strftime("%Y-%m-%d %H:%M UTC")


def _metric_legend(keys: Sequence[str]) -> Paragraph:
    lines = [
        f"<b>{_esc(GUIDES[k].label)}</b>: {_esc(GUIDES[k].explanation)}; {GUIDES[k].better_text}."
        for k in keys
    ]
    return _p("<br/>".join(lines), "small")


def _build(story: list[Flowable], footer: str) -> bytes:
    """The story as an A4 PDF with ``footer`` and the page number on every page."""
    _fonts()
    buf = io.BytesIO()

    def on_page(canvas: Canvas, doc: SimpleDocTemplate) -> None:
        canvas.saveState()
        canvas.setFont(_FONT, 7.5)
        canvas.setFillColor(colors.HexColor("#555555"))
        canvas.drawString(_MARGIN, 10 * mm, footer)
        canvas.drawRightString(_PAGE_W - _MARGIN, 10 * mm, f"page {doc.page}")
        canvas.restoreState()

    doc = SimpleDocTemplate(
        buf,
        pagesize=A4,
        leftMargin=_MARGIN,
        rightMargin=_MARGIN,
        topMargin=_MARGIN,
        bottomMargin=_MARGIN,
        title="MyoReach report",
        author="MyoReach",
    )
    doc.build(story, onFirstPage=on_page, onLaterPages=on_page)
    return buf.getvalue()


def _footer(code: str, actor: str) -> str:
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"MyoReach · patient {code} · made {now} by {actor} · confidential: patient data, "
        "pseudonymised"
    )


# ----------------------------------------------------------------------------- session


def _pass_samples(db: Session, session_id: int, trials: Sequence[Trial]) -> dict[int, NDArray[Any]]:
    """The handle positions (n, 2) [m] of each pass with known times, by pass index."""
    out: dict[int, NDArray[Any]] = {}
    for trial in trials:
        if trial.t_start is None or trial.t_end is None:
            continue
        rows = db.execute(
            select(RobotSample.x, RobotSample.y)
            .where(
                RobotSample.session_id == session_id,
                RobotSample.t >= trial.t_start,
                RobotSample.t <= trial.t_end,
            )
            .order_by(RobotSample.t)
        ).all()
        out[trial.index] = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
    return out


def trajectory_png(path_name: str, passes: dict[int, NDArray[Any]]) -> bytes:
    """The path (dashed) and each pass's hand trajectory, top view [m], as a PNG."""
    fig = Figure(figsize=(7.0, 3.6), dpi=130)
    ax = fig.add_subplot(1, 1, 1)
    if path_name in PATH_NAMES:
        pts = get_path(path_name).points
        ax.plot(pts[:, 0], pts[:, 1], "--", color="0.35", lw=1.6, label="path")
    for index, xy in sorted(passes.items()):
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], lw=1.1, label=f"pass {index + 1}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (left – right)")
    ax.set_ylabel("y [m] (near – far)")
    ax.grid(alpha=0.3)
    ax.legend(
        fontsize=7,
        ncol=min(6, len(passes) + 1),
        loc="upper center",
        bbox_to_anchor=(0.5, -0.18),
        frameon=False,
    )
    fig.tight_layout()
    return _png(fig)


def _metric(trial: Trial, key: str) -> float | None:
    m = trial.metrics
    value = None if m is None else getattr(m, key, None)
    return None if value is None else float(value)


def _session_means(trials: Sequence[Trial], keys: Sequence[str]) -> dict[str, float | None]:
    done = [t for t in trials if t.status == "completed" and t.metrics is not None]
    out: dict[str, float | None] = {}
    for key in keys:
        values = [v for t in done if (v := _metric(t, key)) is not None and np.isfinite(v)]
        out[key] = float(np.mean(values)) if values else None
    return out


def _assistance_story(s: TrainingSession, trials: Sequence[Trial]) -> list[Flowable]:
    """The session's path guidance and speed; pass by pass, with why each changed, unless
    every pass ran the published session's (no guidance, speed 1)."""
    settings = session_assistance(s)
    levels = [stored_pass(t.guidance, t.speed) for t in trials]
    story: list[Flowable] = [_p(f"Assistance: {_esc(describe(settings))}.")]
    if settings == PAPER_ASSISTANCE and all(lv == PAPER_ASSISTANCE.first for lv in levels):
        return story
    rows: list[list[Any]] = [["Pass", "Path guidance", "Speed", "Why it changed"]]
    for t, lv in zip(trials, levels, strict=True):
        rows.append([str(t.index + 1), f"{100 * lv.guidance:.0f} %", f"×{lv.speed:.2f}",
                     _p(_esc(t.assistance_note or "–"), "small")])  # fmt: skip
    widths = [15 * mm, 27 * mm, 20 * mm, _WIDTH - 62 * mm]
    return [*story, _table(rows, widths)]


def _session_story(db: Session, s: TrainingSession, code: str) -> list[Flowable]:
    trials = list(s.trials)
    path = PATH_TITLES.get(s.path, s.path)
    mode = MODE_NAMES.get(s.mode, s.mode)
    done = sum(t.status == "completed" for t in trials)
    facts = [
        ["Patient", code, "Session", f"#{s.id}"],
        [
            "Date",
            _when(s.started_at or s.created_at),
            "Duration",
            _duration(s.started_at, s.ended_at),
        ],
        [
            "Path",
            f"{path} ({s.path})",
            "Status",
            s.status.replace("_", " ") + (f": {s.end_reason}" if s.end_reason else ""),
        ],
        ["Exercise", mode, "Passes", f"{done} completed of {s.planned_passes} planned"],
    ]
    story: list[Flowable] = [_table(facts, [22 * mm, 66 * mm, 22 * mm, _WIDTH - 110 * mm])]
    if s.notes.strip():
        story += [_p("Notes", "h2"), _p(_multiline(s.notes))]
    story += _assistance_story(s, trials)
    story.append(_p("Passes", "h2"))
    head = ["Pass", "Status", *(GUIDES[k].label for k in PASS_METRICS)]
    rows: list[list[Any]] = [head]
    for t in trials:
        status = t.status + (
            f" ({t.end_reason})" if t.end_reason and t.status != "completed" else ""
        )
        rows.append(
            [str(t.index + 1), status, *(GUIDES[k].format(_metric(t, k)) for k in PASS_METRICS)]
        )
    means = _session_means(trials, PASS_METRICS)
    rows.append(["Mean", "completed passes", *(GUIDES[k].format(means[k]) for k in PASS_METRICS)])
    paper = [paper_reference(s.mode, s.path, k) for k in PASS_METRICS]
    if any(v is not None for v in paper):
        rows.append(
            [
                "Paper",
                "reference subject",
                *(
                    "–" if v is None else GUIDES[k].format(v)
                    for k, v in zip(PASS_METRICS, paper, strict=True)
                ),
            ]
        )
    widths = [15 * mm, 27 * mm, *([(_WIDTH - 42 * mm) / len(PASS_METRICS)] * len(PASS_METRICS))]
    story += [_table(rows, widths), Spacer(1, 3), _metric_legend(PASS_METRICS)]
    if not trials:
        story.append(_p("No pass was run in this session."))
    story.append(
        _p(
            "<i>Paper</i>: the values of the published study's subject on the same path and mode "
            "(Figs. 30–42), a reference, not a norm for this patient.",
            "small",
        )
    )
    samples = _pass_samples(db, s.id, trials)
    if any(len(xy) for xy in samples.values()):
        story.append(
            KeepTogether(
                [
                    _p("The hand's path", "h2"),
                    _image(trajectory_png(s.path, samples), _WIDTH),
                    _p("Seen from above; the dashed line is the path to follow.", "small"),
                ]
            )
        )
    return story


def session_report_pdf(db: Session, session_id: int, *, actor: str) -> bytes:
    """A printable PDF of one session (module docstring), audited as ``actor``.

    Raises:
        ReportError: ``not_found``.
    """
    s = db.get(
        TrainingSession,
        session_id,
        options=[selectinload(TrainingSession.trials).selectinload(Trial.metrics)],
    )
    if s is None:
        raise ReportError("not_found", f"no session {session_id}")
    patient = db.get(Patient, s.patient_id)
    code = "?" if patient is None else patient.code
    story: list[Flowable] = [_p(f"Training session #{s.id}: {_esc(code)}", "title")]
    story += _session_story(db, s, code)
    pdf = _build(story, _footer(code, actor))
    record_audit(db, actor[:64], "report", f"session/{s.id}", {"format": "pdf"})
    return pdf


# ----------------------------------------------------------------------------- patient


def _in_period(progress: ProgressOut, period: Period) -> ProgressOut:
    """The progress with only the sessions of ``period``; trends recomputed over them."""
    series: list[ProgressSeries] = []
    for s in progress.series:
        points = [p for p in s.points if period.holds(p.date)]
        if not points:
            continue
        dates = [p.date for p in points]
        trend = {
            name: metric_trend(name, dates, [getattr(p, name) for p in points]) for name in s.trend
        }
        series.append(ProgressSeries(path=s.path, mode=s.mode, points=points, trend=trend))
    return ProgressOut(patient_id=progress.patient_id, series=series)


#: Metrics of the progress chart of a patient report.
CHART_METRICS: Final[tuple[str, ...]] = (*SESSION_METRICS, "sparc")


def progress_chart_png(progress: ProgressOut, scores: Sequence[ClinicalScore] = ()) -> bytes:
    """One panel per metric of :data:`CHART_METRICS` that has values: each (path, mode)'s
    session means over the dates, with its least-squares trend (dashed) from two sessions
    on; with ``scores``, a last panel of the clinical scores (one line per instrument) on the
    same dates; as a PNG."""
    keys = [
        k
        for k in CHART_METRICS
        if any(getattr(p, k) is not None for s in progress.series for p in s.points)
    ]
    n = max(1, len(keys)) + bool(scores)
    fig = Figure(figsize=(7.0, 1.0 + 1.55 * n), dpi=130)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    if scores:
        ax = axes[-1]
        for instrument in sorted({c.instrument for c in scores}):
            mine = sorted((c for c in scores if c.instrument == instrument), key=lambda c: c.date)
            when = [datetime(c.date.year, c.date.month, c.date.day, tzinfo=UTC) for c in mine]
            ax.plot(when, [c.value for c in mine], "D-", ms=4, lw=1.4, label=instrument)
        ax.set_ylabel("clinical scores", fontsize=7.5)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7.5)
    for ax, key in zip(axes, keys, strict=False):
        for i, series in enumerate(progress.series):
            pts = [(p.date, v) for p in series.points if (v := getattr(p, key)) is not None]
            if not pts:
                continue
            dates = [_utc(d) for d, _ in pts]
            y = np.asarray([v for _, v in pts], dtype=np.float64)
            color = f"C{i % 10}"
            label = f"{PATH_TITLES.get(series.path, series.path)}, {series.mode}"
            ax.plot(dates, y, "o-", color=color, ms=4, lw=1.2, label=label)
            if len(pts) >= 2:
                days = np.asarray([(d - dates[0]).total_seconds() / 86_400 for d in dates])
                if np.ptp(days) > 0:
                    slope, icpt = np.polyfit(days, y, 1)
                    ax.plot(
                        [dates[0], dates[-1]],
                        [icpt, icpt + slope * days[-1]],
                        "--",
                        color=color,
                        lw=1.0,
                        alpha=0.8,
                    )
        g = GUIDES[key]
        ax.set_ylabel(f"{g.name}\n({g.better_text})", fontsize=7.5)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7.5)
    if keys:
        axes[0].legend(fontsize=7, loc="best")
    else:
        axes[0].text(0.5, 0.5, "no scored session", ha="center", va="center",
                     transform=axes[0].transAxes)  # fmt: skip
        if len(axes) > 1:  # nothing to draw in the first panel but the scores' dates
            axes[0].set_yticks([])
    axes[-1].set_xlabel("session date (dashed: trend)", fontsize=8)
    fig.autofmt_xdate()
    fig.tight_layout()
    return _png(fig)


def _trend_text(series: ProgressSeries) -> str:
    parts = []
    for key in SESSION_METRICS:
        t = series.trend.get(key)
        if t is None or t.improving is None:
            word = (
                "no clear change" if t is not None and t.change is not None else "too few sessions"
            )
        else:
            word = "improving" if t.improving else "declining"
        parts.append(f"{GUIDES[key].name}: {word}")
    return "; ".join(parts)


def _count(n: int, one: str, many: str | None = None) -> str:
    """``1 pass``, ``3 passes``."""
    return f"{n} {one if n == 1 else many or one + 's'}"


def _plans_story(db: Session, patient: Patient, period: Period) -> list[Flowable]:
    """The treatment plans overlapping the period, each with its adherence week by week up
    to the period's end (or today, if sooner)."""
    day = min(utc_today(), period.end) if period.end else utc_today()
    shown = [
        p
        for p in reversed(plans_of(db, patient.id))
        if (period.end is None or p.start_date <= period.end)
        and (period.start is None or p.end_date >= period.start)
    ]
    if not shown:
        return [_p("Treatment plan", "h2"), _p("No treatment plan covers this period.")]
    story: list[Flowable] = [_p("Treatment plan and adherence", "h2")]
    for plan in shown:
        a = adherence(db, plan, day)
        paths = " → ".join(PATH_TITLES.get(x, x) for x in plan.paths)
        dose = (
            f"<b>{plan.start_date} to {plan.end_date}</b>: "
            f"{_count(plan.sessions_per_week, 'session')} a week of "
            f"{_count(plan.passes_per_session, 'pass', 'passes')}; "
            f"exercise: {_esc(MODE_NAMES.get(plan.mode, plan.mode))}; "
            f"paths in turn: {_esc(paths)} (prescribed by {_esc(plan.prescribed_by or '–')})."
        )
        block: list[Flowable] = [_p(dose)]
        if plan.goal:
            block.append(_p(f"Goal: {_esc(plan.goal)}"))
        ratio = a.ratio
        block.append(
            _p(
                "Adherence: no plan week has ended yet."
                if ratio is None
                else f"Adherence: {a.sessions_done_to_date} of {a.sessions_planned_to_date} "
                f"prescribed sessions took place in the weeks that have ended ({ratio:.0%}); "
                f"{a.passes_done_to_date} of {a.passes_planned_to_date} passes."
            )
        )
        weeks = [
            w
            for w in a.weeks
            if w.state != "coming"
            and (period.start is None or w.end >= period.start)
            and (period.end is None or w.start <= period.end)
        ]
        if weeks:
            rows: list[list[Any]] = [["Week", "Days", "Sessions done", "Passes done", ""]]
            rows += [
                [
                    str(w.index + 1),
                    f"{w.start} to {w.end}",
                    f"{w.sessions_done} of {w.sessions_planned}",
                    f"{w.passes_done} of {w.passes_planned}",
                    "under way" if w.state == "current" else "",
                ]
                for w in weeks
            ]
            block += [Spacer(1, 2), _table(rows, [14 * mm, 50 * mm, 30 * mm, 30 * mm, 24 * mm])]
        block.append(
            _p(
                "A session took place when it was given under the plan and completed at least "
                "one pass; a week counts at most its prescribed sessions.",
                "small",
            )
        )
        story.append(KeepTogether(block))
    return story


def _patient_story(db: Session, patient: Patient, period: Period) -> list[Flowable]:
    sex = patient.sex if patient.sex != "unknown" else "–"
    facts = [
        ["Patient", patient.code, "Period", period.text()],
        ["Age", "–" if patient.age is None else f"{patient.age} years", "Sex", sex],
        [
            "Affected side",
            patient.affected_side.replace("none", "–"),
            "Diagnosis",
            patient.diagnosis or "–",
        ],
    ]
    story: list[Flowable] = [_table(facts, [26 * mm, 62 * mm, 22 * mm, _WIDTH - 110 * mm])]
    story += _plans_story(db, patient, period)
    sessions = [
        s
        for s in db.scalars(
            select(TrainingSession)
            .where(TrainingSession.patient_id == patient.id)
            .options(selectinload(TrainingSession.trials).selectinload(Trial.metrics))
            .order_by(
                func.coalesce(TrainingSession.started_at, TrainingSession.created_at),
                TrainingSession.id,
            )
        )
        if period.holds(s.started_at or s.created_at)
    ]
    # the session means of the completed passes: the progress's own (one rule, one query)
    progress = _in_period(patient_progress(db, patient.id), period)
    points = {pt.session_id: pt for series in progress.series for pt in series.points}
    story.append(_p(f"Sessions ({len(sessions)})", "h2"))
    if sessions:
        rows: list[list[Any]] = [
            [
                "Date",
                "Path",
                "Exercise",
                "Status",
                "Passes",
                *(GUIDES[k].label for k in SESSION_METRICS),
            ]
        ]
        for s in sessions:
            point = points.get(s.id)
            means = {k: None if point is None else getattr(point, k) for k in SESSION_METRICS}
            done = sum(t.status == "completed" for t in s.trials)
            rows.append(
                [
                    _utc(s.started_at or s.created_at).strftime("%Y-%m-%d"),
                    PATH_TITLES.get(s.path, s.path),
                    s.mode,
                    s.status.replace("_", " "),
                    f"{done}/{s.planned_passes}",
                    *(GUIDES[k].format(means[k]) for k in SESSION_METRICS),
                ]
            )
        widths = [20 * mm, 32 * mm, 22 * mm, 22 * mm, 14 * mm]
        rest = (_WIDTH - sum(widths)) / len(SESSION_METRICS)
        story += [
            _table(rows, [*widths, *([rest] * len(SESSION_METRICS))]),
            Spacer(1, 3),
            _metric_legend(SESSION_METRICS),
            _p("Means over the completed passes of each session.", "small"),
        ]
    else:
        story.append(_p("No session in this period."))
    noted = [s for s in sessions if s.notes.strip()]
    if noted:
        story.append(_p("Session notes", "h2"))
        story += [
            _p(
                f"<b>{_utc(s.started_at or s.created_at):%Y-%m-%d}</b> "
                f"({_esc(PATH_TITLES.get(s.path, s.path))}): {_multiline(s.notes)}"
            )
            for s in noted
        ]
    scores = [
        c
        for c in db.scalars(
            select(ClinicalScore)
            .where(ClinicalScore.patient_id == patient.id)
            .order_by(ClinicalScore.date, ClinicalScore.id)
        )
        if period.holds(datetime(c.date.year, c.date.month, c.date.day, tzinfo=UTC))
    ]
    if progress.series:
        block: list[Flowable] = [_p("Progress", "h2")]
        block += [
            _p(f"<b>{_esc(PATH_TITLES.get(s.path, s.path))}, {s.mode}</b>: {_esc(_trend_text(s))}.")
            for s in progress.series
        ]
        block += [
            _image(progress_chart_png(progress, scores), _WIDTH * 0.9),
            _p(
                "One point per session (mean of its completed passes); a trend needs two "
                "sessions or more. The clinical scores of the period, if any, are drawn last "
                "on the same dates.",
                "small",
            ),
        ]
        story.append(KeepTogether(block))
    if scores:
        rows = [["Date", "Instrument", "Score"]]
        rows += [[str(c.date), c.instrument, f"{c.value:g}"] for c in scores]
        scores_part: Flowable = _table(rows, [28 * mm, 50 * mm, 28 * mm])
    else:
        scores_part = _p("No clinical score recorded in this period.")
    story.append(KeepTogether([_p("Clinical scores", "h2"), scores_part]))
    notes = patient.notes.strip()
    story.append(
        KeepTogether(
            [
                _p("Notes", "h2"),
                _p(_multiline(notes) if notes else "No notes."),
            ]
        )
    )
    return story


def patient_report_pdf(
    db: Session, patient_id: int, period: Period | None = None, *, actor: str
) -> bytes:
    """A printable PDF of a patient's sessions, progress, scores and notes over ``period``
    (module docstring), audited as ``actor``.

    Raises:
        ReportError: ``not_found``.
    """
    patient = db.get(Patient, patient_id)
    if patient is None:
        raise ReportError("not_found", f"no patient with id {patient_id}")
    period = period or Period()
    story: list[Flowable] = [_p(f"Rehabilitation report: {_esc(patient.code)}", "title")]
    story += _patient_story(db, patient, period)
    pdf = _build(story, _footer(patient.code, actor))
    detail = {"format": "pdf", "from": str(period.start or ""), "to": str(period.end or "")}
    record_audit(db, actor[:64], "report", f"patient/{patient.id}", detail)
    return pdf
