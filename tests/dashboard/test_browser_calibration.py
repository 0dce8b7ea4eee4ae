"""The calibration wizard's MVC step in headless Chromium: record, skip and redo muscles; the
per-channel MVC is stored (real SQLite file) and shown per muscle. Screenshot to
``test-artifacts/dashboard/``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sqlalchemy import select

from myoreach.channels import CHANNEL_NAMES
from myoreach.storage import Calibration, RecordingRow
from myoreach_dashboard.records import PatientInput

from .test_browser import _app, choose, dismiss_notifications, log_in, new_page

pytestmark = [pytest.mark.browser, pytest.mark.slow]

__all__ = ["new_page"]  # the fixture, reused


def _label(muscle: str) -> str:
    return muscle.replace("_", " ")


def test_mvc_step_records_skips_redoes_and_stores(
    db_url: str, tmp_path: Path, new_page, artifacts_dir: Path, grid: object
) -> None:
    app = _app(db_url, tmp_path, grid, calibration_speedup=5.0)
    try:
        pid = app.records.create_patient(PatientInput(code="P-MVC")).id
        page = new_page()
        log_in(page, app.url)
        page.get_by_role("button", name="Log out").wait_for()
        dismiss_notifications(page)
        choose(page, "Patient", "P-MVC")
        page.get_by_role("button", name="Open patient").click()
        page.get_by_text("Patient P-MVC").first.wait_for()
        page.get_by_role("tab", name="Calibration").click()
        page.get_by_role("button", name="Start MVC step").click()
        page.get_by_text("MVC step started").wait_for()
        for i, m in enumerate(CHANNEL_NAMES):
            if m == "supraspinatus":
                page.get_by_role("button", name="Skip muscle").click()
                page.get_by_text("Skipped supraspinatus").wait_for()
                continue
            page.get_by_role("button", name=f"Record {_label(m)}").click()
            if i == 0:  # the cue names the muscle and the manoeuvre, with its countdown
                page.get_by_text(re.compile(r"latissimus dorsi — (get ready|CONTRACT)")).wait_for()
                page.screenshot(path=artifacts_dir / "12_calibration_mvc_cue.png")
            page.get_by_text(re.compile(rf"Recorded {_label(m)} \(contraction")).wait_for()
        page.get_by_text(re.compile(r"Saved MVC calibration #\d+ \(10 trials\)")).wait_for()
        page.get_by_role("cell", name=re.compile(r"\(estimated\)")).wait_for()
        # redo the biceps: saved again as a new calibration
        choose(page, "Redo muscle", "biceps_brachii")
        page.get_by_role("button", name="Redo", exact=True).click()
        page.get_by_role("button", name="Record biceps brachii").click()
        page.get_by_text(re.compile(r"Saved MVC calibration #\d+ \(10 trials\)")).wait_for()
        page.get_by_role("cell", name="biceps brachii").wait_for()
        page.screenshot(path=artifacts_dir / "13_calibration_mvc_stored.png", full_page=True)
        with app.session_factory() as db:
            cals = db.scalars(select(Calibration).where(Calibration.patient_id == pid)).all()
            assert len(cals) == 2 and all(len(c.mvc) == 11 for c in cals)
            kinds = db.scalars(select(RecordingRow.kind)).all()
            assert kinds == ["mvc"] * 20
        # stopping midway stores nothing more
        page.get_by_role("button", name="Start MVC step").click()
        page.get_by_role("button", name="Record latissimus dorsi").click()
        page.get_by_role("button", name="Stop MVC step").click()
        page.get_by_text("MVC step stopped; nothing saved.").wait_for()
        with app.session_factory() as db:
            assert len(db.scalars(select(Calibration)).all()) == 2
        assert not app.loop_errors, list(app.loop_errors)
    finally:
        app.stop()
