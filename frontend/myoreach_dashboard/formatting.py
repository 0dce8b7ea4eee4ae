"""Markdown renderings of dashboard data (pure functions, tested without a browser)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from myoreach.metrics.guide import GUIDES, PATH_TITLES
from myoreach.tasks import DIRECTION_NAMES
from myoreach.tasks.assistance import stored_pass
from myoreach_dashboard.records import METRIC_NAMES, PatientDetail, PatientSummary, TrialRow

#: Each shown metric's plain-language name with its paper symbol (:mod:`myoreach.metrics.guide`).
METRIC_LABELS: dict[str, str] = {k: GUIDES[k].label for k in METRIC_NAMES}
#: Short column heads of the past-passes table, explained by :func:`metrics_legend`.
_SHORT: dict[str, str] = {
    "smoothness": "λs",
    "range_deviation": "λd",
    "normalized_path_length": "λl",
    "sparc": "SPARC",
}


def metrics_legend() -> str:
    """One line naming each short column head in words, with which way is better."""
    return " · ".join(
        f"{_SHORT[k]}: {GUIDES[k].name.lower()} ({GUIDES[k].better_text})" for k in METRIC_NAMES
    )


def _opt(v: object, unit: str = "") -> str:
    return "–" if v is None or v == "" else f"{v}{unit}"


def patients_table(patients: Sequence[PatientSummary]) -> str:
    """The patients list as a markdown table (code, age, sex, side, diagnosis, sessions)."""
    if not patients:
        return "_No patients match._"
    rows = [
        "| Code | Age | Sex | Side | Diagnosis | Sessions |",
        "|---|---|---|---|---|---|",
    ]
    rows += [
        f"| {p.code}{' (archived)' if p.archived else ''} | {_opt(p.age)} | {p.sex} "
        f"| {p.affected_side} | {_opt(p.diagnosis)} "
        f"| {p.n_sessions} |"
        for p in patients
    ]
    return "\n".join(rows)


def _duration(seconds: float | None) -> str:
    """``3 min 07 s``; ``–`` when unknown."""
    if seconds is None:
        return "–"
    minutes, rest = divmod(round(seconds), 60)
    return f"{minutes} min {rest:02d} s" if minutes else f"{rest} s"


def pass_assistance(guidance: float | None, speed: float | None) -> str:
    """A pass's path guidance and speed as table cells: ``40 % | ×1.10`` (passes stored
    before they were kept ran with the published 0 % and ×1.00)."""
    lv = stored_pass(guidance, speed)
    return f"{100 * lv.guidance:.0f} % | ×{lv.speed:.2f}"


def patient_page(d: PatientDetail) -> str:
    """Demographics, clinical scores, past sessions (newest first, with their duration,
    status, passes done, plan and notes) and their passes of one patient as markdown."""
    p = d.patient
    lines = [
        f"### Patient {p.code}",
        f"Age {_opt(p.age, ' y')} · sex {p.sex} · height {_opt(d.height_cm, ' cm')} · "
        f"weight {_opt(d.weight_kg, ' kg')} · affected side {p.affected_side}",
        f"Diagnosis: {_opt(p.diagnosis)}",
        "",
        "**Clinical scores**",
    ]
    if d.scores:
        lines += ["| Date | Instrument | Value |", "|---|---|---|"]
        lines += [f"| {s.date} | {s.instrument} | {s.value:g} |" for s in d.scores]
    else:
        lines.append("_none recorded_")
    lines += ["", f"**Past sessions** ({p.n_sessions})"]
    if d.sessions:
        lines += [
            "| Date | Session | Path | Exercise | Status | Duration | Passes done | Plan | Notes |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for s in reversed(d.sessions):  # newest first
            when = "–" if s.started_at is None else s.started_at.strftime("%Y-%m-%d %H:%M")
            notes = s.notes.replace("\n", " ").replace("|", "/")
            lines.append(
                f"| {when} | {s.session_id} | {PATH_TITLES.get(s.path, s.path)} | {s.mode} "
                f"| {s.status.replace('_', ' ')} | {_duration(s.duration_s)} "
                f"| {s.passes_done} of {s.passes_planned} "
                f"| {'–' if s.plan_id is None else f'plan {s.plan_id}'} "
                f"| {notes[:60] + ('…' if len(notes) > 60 else '') or '–'} |"
            )
        lines += ["", "**Passes**"]
    if d.trials:
        heads = " | ".join(_SHORT[k] for k in METRIC_NAMES)
        lines += [
            f"| Date | Session | Pass | Path | Mode | Status | Guidance | Speed | {heads} |",
            "|---|---|---|---|---|---|---|---|" + "---|" * len(METRIC_NAMES),
        ]
        for t in d.trials:
            m = [f"{t.metrics[k]:.3f}" if k in t.metrics else "–" for k in METRIC_NAMES]
            when = "–" if t.started_at is None else t.started_at.strftime("%Y-%m-%d")
            lines.append(
                f"| {when} | {t.session_id} | {t.index + 1} | {PATH_TITLES.get(t.path, t.path)} "
                f"| {t.mode} | {t.status} | {pass_assistance(t.guidance, t.speed)} | "
                + " | ".join(m) + " |"
            )
        lines += ["", f"_{metrics_legend()}_"]
    else:
        lines.append("_no sessions yet_")
    return "\n".join(lines)


def metrics_comparison(
    current: dict[str, float],
    previous: Sequence[TrialRow],
    path: str,
    mode: str,
    status: str = "completed",
) -> str:
    """This pass's metrics (and its status, when not completed) next to the mean of the
    previous *completed* passes on the same path and mode (a stopped or interrupted pass
    says nothing about the patient's movement)."""
    prev = [
        t.metrics
        for t in previous
        if t.path == path and t.mode == mode and t.metrics and t.status == "completed"
    ]
    title = "**Pass metrics**" if status == "completed" else f"**Pass metrics ({status})**"
    lines = [
        f"{title} ({path}, {mode})",
        "",
        f"| Metric | This pass | Previous mean (n={len(prev)}) | |",
        "|---|---|---|---|",
    ]
    for k in METRIC_NAMES:
        now = f"{current[k]:.3f}" if k in current else "–"
        before = f"{np.mean([m[k] for m in prev]):.3f}" if prev else "–"
        lines.append(f"| {METRIC_LABELS[k]} | {now} | {before} | {GUIDES[k].better_text} |")
    return "\n".join(lines)


def probabilities_bar(probabilities: NDArray[np.float64], intent: int) -> str:
    """Class probabilities as a markdown table of text bars; the applied intent in bold."""
    lines = ["| Class | p | |", "|---|---|---|"]
    for k, p in enumerate(probabilities):
        name = f"{k} {DIRECTION_NAMES[k]}"
        if k == intent:
            name = f"**{name}**"
        lines.append(f"| {name} | {p:.2f} | {'█' * round(10 * float(p))} |")
    return "\n".join(lines)
