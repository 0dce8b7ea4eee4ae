"""Printable PDF reports, made from a real (migrated) SQLite file and read back with pypdf."""

from __future__ import annotations

import io
from datetime import UTC, date, datetime, timedelta

import numpy as np
import pytest
from pypdf import PdfReader
from sqlalchemy import select

from myoreach.metrics import compute_metrics
from myoreach.metrics.guide import GUIDES, paper_reference
from myoreach.services import reports
from myoreach.services import sessions as svc
from myoreach.services.consents import ConsentFields
from myoreach.services.patients import PatientFields, ScoreFields, add_score, create_patient
from myoreach.services.plans import PlanFields, prescribe
from myoreach.services.reports import Period, ReportError
from myoreach.storage import AuditEntry, RobotSample, TrainingSession
from myoreach.tasks import get_path

#: The treatment consent the report tests' patients gave (needed before a session).
CONSENT = ConsentFields(date(2026, 1, 5))


def text_of(pdf: bytes) -> str:
    """The PDF's text, whitespace folded (a table cell may wrap)."""
    assert pdf.startswith(b"%PDF-")
    reader = PdfReader(io.BytesIO(pdf))
    return " ".join(" ".join(page.extract_text() or "" for page in reader.pages).split())


def circle_pass(t0: float, seconds: float, wobble: float) -> tuple[np.ndarray, np.ndarray]:
    """Once round the circle from session time ``t0`` [s] at 60 Hz: times (n,), positions
    (n, 2) [m], the radius wobbling by ``wobble`` [m] (a less steady patient)."""
    path = get_path("circle")
    t = t0 + np.arange(0.0, seconds, 1 / 60)
    a = (t - t0) / seconds * path.length
    xy = np.column_stack([np.interp(a, path.arc, path.points[:, 0]),
                          np.interp(a, path.arc, path.points[:, 1])])  # fmt: skip
    centre = path.points.mean(axis=0)
    r = xy - centre
    xy = centre + r * (1 + wobble * np.sin(12 * np.pi * (t - t0) / seconds))[:, None]
    return t, xy


def run_session(db, patient_id: int, wobbles: list[float], day: datetime,  # type: ignore[no-untyped-def]
                assistance=None, levels=None, notes=None) -> TrainingSession:
    """A closed-loop circle session with one pass per wobble, its samples stored and each
    pass scored by the services layer; ``day``: its start; ``assistance``: the session's,
    ``levels`` and ``notes`` each pass's (default: the published session's)."""
    s = svc.plan_session(db, patient_id=patient_id, clinician_id=None, mode="closed-loop",
                         path="circle", passes=len(wobbles), actor="dr_ada",
                         assistance=assistance)  # fmt: skip
    svc.mark_running(db, s.id, actor="dr_ada")
    t0 = 0.5
    for i, wobble in enumerate(wobbles):
        t, xy = circle_pass(t0, 8.0, wobble)
        svc.begin_pass(db, s.id, i, "circle", float(t[0]),
                       assistance=None if levels is None else levels[i],
                       note="" if notes is None else notes[i])  # fmt: skip
        db.add_all(RobotSample(session_id=s.id, t=float(ti), x=float(x), y=float(y))
                   for ti, (x, y) in zip(t, xy, strict=True))  # fmt: skip
        db.commit()
        svc.end_pass(db, s.id, i, "completed", t_end=float(t[-1]))
        t0 = float(t[-1]) + 1.0
    svc.finish_session(db, s.id, "completed")
    s.started_at, s.ended_at = day, day + timedelta(minutes=3, seconds=7)
    db.commit()
    return s


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        yield s


def test_a_session_report_holds_every_pass_in_plain_words_with_the_paper_and_is_audited(
    db,
) -> None:
    p = create_patient(
        db, "P-042", PatientFields(age=63, affected_side="left"), actor="dr_ada", consent=CONSENT
    )
    s = run_session(db, p.id, [0.0, 0.04], datetime(2026, 3, 2, 9, 30, tzinfo=UTC))
    svc.set_session_notes(db, s.id, "Tired after pass 2.", actor="dr_ada")
    pdf = reports.session_report_pdf(db, s.id, actor="dr_ada")
    text = text_of(pdf)
    assert "P-042" in text and f"#{s.id}" in text and "2026-03-02 09:30 UTC" in text
    assert "3 min 07 s" in text and "2 completed of 2 planned" in text
    assert "Notes Tired after pass 2." in text
    for key in reports.PASS_METRICS:  # plain names, symbol, which way is better
        assert GUIDES[key].name in text and GUIDES[key].better_text in text
    assert "Smoothness (λs)" in text and "Staying on the path (λd)" in text
    # the stored metrics of each pass, as the services layer scored them
    t, xy = circle_pass(0.5, 8.0, 0.04)
    wobbly = compute_metrics(t, xy, get_path("circle"))
    assert f"{wobbly.smoothness:.2f}" in text and f"{wobbly.range_deviation:.3f}" in text
    assert f"{wobbly.range_deviation:.3f}" != "1.000"  # the wobble shows
    paper = paper_reference("closed-loop", "circle", "normalized_path_length")
    assert paper == 1.10 and "Paper reference subject" in text and "1.10" in text
    assert "The hand's path" in text  # the trajectory plot
    assert "Assistance: the published session's (no path guidance, speed ×1.00)." in text
    assert "Why it changed" not in text  # no per-pass assistance table for it
    entry = db.scalars(select(AuditEntry).where(AuditEntry.action == "report")).one()
    assert (entry.actor, entry.target, entry.detail) == ("dr_ada", f"session/{s.id}",
                                                         {"format": "pdf"})  # fmt: skip


def test_a_session_report_gives_each_passs_assistance_and_why_it_changed(db) -> None:
    from myoreach.tasks.assistance import PassAssistance

    p = create_patient(db, "P-043", PatientFields(), actor="dr_ada", consent=CONSENT)
    s = run_session(
        db, p.id, [0.0, 0.0], datetime(2026, 3, 3, 9, 30, tzinfo=UTC),
        assistance={"adaptive": True, "guidance": 0.6, "guidance_min": 0.2, "speed_max": 1.2},
        levels=[PassAssistance(0.6, 1.0), PassAssistance(0.42, 1.1)],
        notes=["", "error 0.0 mm <= 5 mm: guidance 0.60 -> 0.42, speed 1.00 -> 1.10"],
    )  # fmt: skip
    text = text_of(reports.session_report_pdf(db, s.id, actor="dr_ada"))
    assert ("Assistance: adapts to the patient, from 60 % path guidance, speed ×1.00 "
            "(guidance 20-100 %, speed ×0.50-1.20, target 5 mm).") in " ".join(text.split())
    assert "Why it changed" in text and "60 % ×1.00" in text and "42 % ×1.10" in text
    assert "guidance 0.60 -> 0.42" in text


def test_a_patient_report_covers_its_period_only(db) -> None:
    p = create_patient(db, "P-7", PatientFields(diagnosis="stroke", notes="Uses a cane."),
                       actor="dr_ada", consent=CONSENT)  # fmt: skip
    plan = prescribe(db, p.id, PlanFields("closed-loop", ("circle",), 2, 1, date(2026, 2, 2),
                     date(2026, 2, 22), goal="Reach the far side"), actor="dr_ada")  # fmt: skip
    for day, wobble in [(3, 0.06), (10, 0.03), (17, 0.01)]:
        s = run_session(db, p.id, [wobble], datetime(2026, 2, day, 10, tzinfo=UTC))
        s.plan_id = plan.id  # given under the plan (its days are past: set here)
        db.commit()
    svc.set_session_notes(db, s.id, "Reached the far side unaided.", actor="dr_ada")
    run_session(db, p.id, [0.0], datetime(2026, 4, 1, 10, tzinfo=UTC))  # outside the period
    add_score(db, p.id, ScoreFields("FMA-UE", 31, date(2026, 2, 2)), actor="dr_ada")
    add_score(db, p.id, ScoreFields("FMA-UE", 38, date(2026, 4, 2)), actor="dr_ada")
    period = Period(date(2026, 2, 1), date(2026, 2, 28))
    text = text_of(reports.patient_report_pdf(db, p.id, period, actor="dr_ada"))
    assert "P-7" in text and "2026-02-01 to 2026-02-28" in text and "stroke" in text
    assert "Sessions (3)" in text
    assert all(f"2026-02-{d:02d}" in text for d in (3, 10, 17)) and "2026-04-01" not in text
    assert "Staying on the path: improving" in text  # the wobble shrank over February
    assert "FMA-UE" in text and "31" in text and "2026-04-02" not in text
    assert "Uses a cane." in text
    assert "Session notes 2026-02-17 (Circle): Reached the far side unaided." in text
    # the plan: three weeks of two sessions, one took place in each
    assert "2026-02-02 to 2026-02-22: 2 sessions a week of 1 pass" in text
    assert "Goal: Reach the far side" in text and "prescribed by dr_ada" in text
    assert "Adherence: 3 of 6 prescribed sessions took place" in text and "(50%)" in text
    assert "2026-02-16 to 2026-02-22 1 of 2" in text
    entry = db.scalars(select(AuditEntry).where(AuditEntry.action == "report")).one()
    assert entry.target == f"patient/{p.id}"
    assert entry.detail == {"format": "pdf", "from": "2026-02-01", "to": "2026-02-28"}


def test_an_empty_period_and_bad_requests(db) -> None:
    p = create_patient(db, "P-8", consent=CONSENT, actor="dr_ada")
    text = text_of(reports.patient_report_pdf(db, p.id, Period(date(2030, 1, 1)), actor="x"))
    assert "No session in this period." in text and "No clinical score" in text
    assert "No treatment plan covers this period." in text
    with pytest.raises(ReportError, match="after it ends"):
        Period(date(2026, 2, 2), date(2026, 2, 1))
    for make in (lambda: reports.session_report_pdf(db, 99, actor="x"),
                 lambda: reports.patient_report_pdf(db, 99, actor="x")):  # fmt: skip
        with pytest.raises(ReportError) as info:
            make()
        assert info.value.kind == "not_found"
    actions = db.scalars(select(AuditEntry.action).where(AuditEntry.action == "report")).all()
    assert actions == ["report"]  # the refused ones are not audited


def test_myoreach_report_writes_the_pdfs_and_refuses_bad_requests(
    migrated_factory, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from myoreach.cli.main import app

    with migrated_factory() as db:
        p = create_patient(db, "P-CLI", consent=CONSENT, actor="dr_ada")
        s = run_session(db, p.id, [0.02], datetime(2026, 2, 3, 10, tzinfo=UTC))
        url = str(db.get_bind().url)
    runner = CliRunner()
    out = tmp_path / "reports" / "p.pdf"
    r = runner.invoke(app, ["report", "--patient", "P-CLI", "--from", "2026-02-01",
                            "--out", str(out), "--url", url])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "from 2026-02-01" in text_of(out.read_bytes()) and "Sessions (1)" in text_of(
        out.read_bytes()
    )
    one = tmp_path / "s.pdf"
    r = runner.invoke(app, ["report", "--patient", "P-CLI", "--session", str(s.id),
                            "--out", str(one), "--url", url])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert f"Training session #{s.id}: P-CLI" in text_of(one.read_bytes())
    for bad, message in [
        (["--patient", "NOBODY"], "no patient"),
        (["--patient", "P-CLI", "--session", "999"], "no session 999"),
        (["--patient", "P-CLI", "--from", "2026-13-01"], "YYYY-MM-DD"),
        (["--patient", "P-CLI", "--from", "2026-03-01", "--to", "2026-02-01"], "after it ends"),
        (["--patient", "P-CLI", "--session", str(s.id), "--from", "2026-02-01"], "patient report"),
    ]:
        target = tmp_path / "bad.pdf"
        r = runner.invoke(app, ["report", *bad, "--out", str(target), "--url", url])
        assert r.exit_code == 1 and message in r.output, (bad, r.output)
        assert not target.exists()
    with migrated_factory() as db:
        made = db.scalars(select(AuditEntry).where(AuditEntry.action == "report")).all()
    assert [(e.actor, e.target) for e in made] == [("cli", f"patient/{p.id}"),
                                                   ("cli", f"session/{s.id}")]  # fmt: skip


def test_the_progress_chart_draws_the_clinical_scores_in_a_panel_of_their_own(db) -> None:
    import struct

    from myoreach.services.progress import ProgressOut, patient_progress
    from myoreach.storage import ClinicalScore

    p = create_patient(db, "P-9", consent=CONSENT, actor="dr_ada")
    for day, wobble in [(3, 0.06), (10, 0.03)]:
        run_session(db, p.id, [wobble], datetime(2026, 2, day, 10, tzinfo=UTC))
    add_score(db, p.id, ScoreFields("FMA-UE", 31, date(2026, 2, 2)), actor="dr_ada")
    add_score(db, p.id, ScoreFields("FMA-UE", 36, date(2026, 2, 11)), actor="dr_ada")
    progress = patient_progress(db, p.id)
    scores = db.scalars(select(ClinicalScore)).all()

    def height(png: bytes) -> int:  # the IHDR chunk: width, height [px]
        assert png.startswith(b"\x89PNG")
        return int(struct.unpack(">II", png[16:24])[1])

    def panels(png: bytes) -> float:  # the figure is 1 in + 1.55 in a panel, at 130 dpi
        return (height(png) / 130 - 1.0) / 1.55

    # λs, λd, λl and SPARC of the two sessions; then the same and a panel of the scores
    assert panels(reports.progress_chart_png(progress)) == pytest.approx(4, abs=0.01)
    assert panels(reports.progress_chart_png(progress, scores)) == pytest.approx(5, abs=0.01)
    # scores without a scored session: the empty panel and the scores'
    empty = ProgressOut(patient_id=p.id, series=[])
    assert panels(reports.progress_chart_png(empty, scores)) == pytest.approx(2, abs=0.01)
