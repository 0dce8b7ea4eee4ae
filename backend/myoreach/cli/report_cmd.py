"""``myoreach report``: a printable PDF of a patient (over a period) or of one session.

The same reports as the API's ``/patients/{id}/report.pdf`` and ``/sessions/{id}/report.pdf``
(:mod:`myoreach.services.reports`), written to the audit log as made by ``cli``.
"""

from __future__ import annotations

import datetime as dt
import os
import tempfile
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from sqlalchemy import select

from myoreach.cli.database import open_database

_console = Console(stderr=True)


def _fail(message: str) -> NoReturn:
    _console.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=1)


def _day(text: str | None, what: str) -> dt.date | None:
    if text is None:
        return None
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        _fail(f"{what} must be a date YYYY-MM-DD, got {text!r}")


def _write(out: Path, pdf: bytes) -> None:
    """``pdf`` to ``out`` in one step: a temporary file beside it, then renamed (an
    interrupted write leaves no half a report)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(pdf)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def report_cmd(
    patient: Annotated[str, typer.Option("--patient", help="The patient's code, e.g. P001.")],
    out: Annotated[Path, typer.Option("--out", help="The PDF file to write.")],
    session: Annotated[
        int | None,
        typer.Option("--session", help="One session of the patient (default: the patient)."),
    ] = None,
    date_from: Annotated[
        str | None, typer.Option("--from", help="First day of a patient report, YYYY-MM-DD.")
    ] = None,
    date_to: Annotated[
        str | None, typer.Option("--to", help="Last day of a patient report, YYYY-MM-DD.")
    ] = None,
    url: Annotated[str | None, typer.Option("--url", help="SQLAlchemy URL")] = None,
) -> None:
    """Write a printable PDF report of a patient (sessions, progress with trends, clinical
    scores, notes; optionally --from/--to) or of one of the patient's sessions (--session)."""
    from myoreach.services import reports
    from myoreach.storage import Patient, TrainingSession

    if out.suffix.lower() != ".pdf":
        _fail(f"--out must name a .pdf file, got {out}")
    start, end = _day(date_from, "--from"), _day(date_to, "--to")
    if session is not None and (start or end):
        _fail("--from and --to are for a patient report, not with --session")
    with open_database(url) as db:
        p = db.scalar(select(Patient).where(Patient.code == patient.strip()))
        if p is None:
            _fail(f"no patient with code {patient!r}")
        try:
            if session is not None:
                s = db.get(TrainingSession, session)
                if s is None or s.patient_id != p.id:
                    _fail(f"patient {p.code} has no session {session}")
                pdf = reports.session_report_pdf(db, s.id, actor="cli")
            else:
                pdf = reports.patient_report_pdf(
                    db, p.id, reports.Period(start, end), actor="cli"
                )
        except reports.ReportError as exc:
            _fail(str(exc))
    _write(out, pdf)
    _console.print(f"wrote {out} ({len(pdf) / 1024:.0f} kB)")


def register(app: typer.Typer) -> None:
    """Add ``myoreach report`` to ``app``."""
    app.command("report")(report_cmd)
