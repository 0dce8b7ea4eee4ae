"""Session export from the dashboard in all the API's formats, EDF+ included, and the EMG
the dashboard records for it (:class:`SessionEmgRecorder`)."""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import get_args

import numpy as np
import pyedflib
import pytest
from pypdf import PdfReader
from sqlalchemy import select

from myoreach.channels import CHANNEL_NAMES, EMG_FS, N_CHANNELS
from myoreach.services.export.edf_export import edf_label
from myoreach.storage import AuditEntry, TrainingSession, iter_emg_chunks
from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.emg_recording import SessionEmgRecorder
from myoreach_dashboard.records import (
    EXPORT_FORMATS,
    PatientInput,
    PatientRecords,
    RecordError,
    Viewer,
)

from .conftest import CLINICIAN_ID, CONSENT
from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    choose,
    dismiss_notifications,
    log_in,
    new_page,  # noqa: F401
)

FS = int(EMG_FS)  #: [Hz] as an integer sample count per second


def _session(records: PatientRecords, code: str = "P-500") -> int:
    new = PatientInput(code=code)
    pid = records.create_patient(new, consent=CONSENT, creator_id=CLINICIAN_ID).id
    return records.start_session(pid, None, "open-loop", "circle", actor="dr_ada")


def _exports(session_factory, sid: int) -> list[tuple[str, dict]]:
    with session_factory() as db:
        rows = db.scalars(
            select(AuditEntry).where(AuditEntry.action == "export").order_by(AuditEntry.id)
        ).all()
        return [(r.actor, r.detail) for r in rows if r.target == f"session/{sid}"]


def test_the_dashboard_offers_the_api_formats() -> None:
    from myoreach.api.routers.sessions import ExportFormat

    assert set(EXPORT_FORMATS) == set(get_args(ExportFormat))


def test_recorder_writes_whole_blocks_then_the_rest(session_factory) -> None:
    records = PatientRecords(session_factory)
    sid = _session(records)
    rec = SessionEmgRecorder(records, block_samples=1000)
    rng = np.random.default_rng(0)
    data = (1e-4 * rng.standard_normal((2_500, N_CHANNELS))).astype(np.float32)
    for start in range(0, 2_500, 33):  # ~ the runner's 1/60 s chunks at 2000 Hz
        rec.push(sid, data[start : start + 33])
    assert rec.flush() == 2
    with session_factory() as db:
        assert [b.seq for b in iter_emg_chunks(db, session_id=sid)] == [0, 1]
    assert rec.close() == 1
    assert rec.close() == 0
    other = _session(records, "P-501")
    rec.push(other, data[:10])
    assert rec.close() == 1
    with session_factory() as db:
        blocks = list(iter_emg_chunks(db, session_id=sid))
        (first_of_other,) = iter_emg_chunks(db, session_id=other)
    assert [b.t0 for b in blocks] == [0.0, 1000 / EMG_FS, 2000 / EMG_FS]
    np.testing.assert_array_equal(np.concatenate([b.data for b in blocks]), data)
    assert first_of_other.seq == 0 and first_of_other.t0 == 0.0
    assert not rec.errors


def test_edf_export_carries_the_11_channels_and_is_logged(session_factory, tmp_path) -> None:
    records = PatientRecords(session_factory)
    sid = _session(records)
    empty = _session(records, "P-502")
    t = np.arange(3 * FS) / FS
    amp = 1e-4 * (1 + np.arange(N_CHANNELS))  # channel c: (c + 1) · 100 µV at 10·(c + 1) Hz
    data = (amp * np.sin(2 * np.pi * 10 * np.outer(t, 1 + np.arange(N_CHANNELS)))).astype(
        np.float32
    )
    for seq in range(3):
        block = data[seq * FS : (seq + 1) * FS]
        records.add_emg_chunk(sid, seq, float(seq), EMG_FS, block)
    raw = records.export_session(sid, "edf", "dr_ada")
    path = tmp_path / "s.edf"
    path.write_bytes(raw)
    with pyedflib.EdfReader(str(path)) as f:
        assert f.signals_in_file == N_CHANNELS == 11
        assert f.getSignalLabels() == [edf_label(n) for n in CHANNEL_NAMES]
        for c in range(N_CHANNELS):
            assert f.getSampleFrequency(c) == EMG_FS
            got = f.readSignal(c)  # [µV]
            lsb = (f.getPhysicalMaximum(c) - f.getPhysicalMinimum(c)) / 65535
            np.testing.assert_allclose(got, 1e6 * data[:, c], atol=lsb)
    assert _exports(session_factory, sid) == [("dr_ada", {"format": "edf"})]
    with pytest.raises(RecordError, match="no EMG"):
        records.export_session(empty, "edf", "dr_ada")
    assert not list(tmp_path.glob("myoreach-export-*"))
    with pytest.raises(RecordError, match=f"EMG chunk 2 of session {sid}"):
        records.add_emg_chunk(sid, 2, 2.0, EMG_FS, data[:10])


def test_reports_are_the_services_pdfs_for_the_care_team_only(session_factory) -> None:
    records = PatientRecords(session_factory)
    sid = _session(records, "P-REP")
    with session_factory() as db:
        pid = db.get(TrainingSession, sid).patient_id
    mine = Viewer(CLINICIAN_ID, "dr_ada", "clinician")
    one = PdfReader(io.BytesIO(records.report_pdf(pid, sid, "dr_ada", mine)))
    assert f"Training session #{sid}: P-REP" in one.pages[0].extract_text()
    whole = PdfReader(io.BytesIO(records.report_pdf(pid, None, "dr_ada", mine)))
    assert "Rehabilitation report: P-REP" in whole.pages[0].extract_text()
    # nobody's care team
    other = records.create_patient(PatientInput(code="P-OTHER"), consent=CONSENT).id
    with pytest.raises(RecordError, match="no patient"):
        records.report_pdf(other, None, "dr_ada", mine)
    with pytest.raises(RecordError, match="of this patient"):
        records.report_pdf(other, sid, "dr_ada", None)
    with session_factory() as db:
        made = db.scalars(select(AuditEntry).where(AuditEntry.action == "report")).all()
    assert [(e.actor, e.target) for e in made] == [("dr_ada", f"session/{sid}"),
                                                   ("dr_ada", f"patient/{pid}")]  # fmt: skip


@pytest.mark.browser
@pytest.mark.slow
def test_run_a_session_then_download_its_edf(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    session_factory,
    artifacts_dir: Path,
) -> None:
    """A short session run from the dashboard (virtual patient), stopped, then its EDF+
    downloaded from the Patients tab: the virtual patient's 11 channels, as long as the run."""
    app.records.create_patient(PatientInput(code="P-600"), consent=CONSENT, creator_id=CLINICIAN_ID)
    page = new_page()
    log_in(page, app.url)
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    choose(page, "Patient", "P-600")
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text("Patient P-600").first.wait_for()
    page.get_by_role("tab", name="Session").click()
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    time.sleep(2.0)
    page.get_by_role("button", name="Stop session").click()
    page.get_by_text("Session: finished").wait_for()
    sid = app.runner.session_id
    assert sid is not None

    page.get_by_role("tab", name="Patients").click()
    page.get_by_text("Progress and export").click()
    choose(page, "Format", "edf")
    with page.expect_download() as download:
        page.get_by_role("button", name="Download session").click()
    saved = artifacts_dir / download.value.suggested_filename
    download.value.save_as(saved)
    assert saved.name == f"myoreach_session_{sid}.edf"
    page.get_by_text(f"Exported session {sid} (edf").wait_for()
    page.screenshot(path=artifacts_dir / "21_export_edf.png")
    with pyedflib.EdfReader(str(saved)) as f:
        assert f.getSignalLabels() == [edf_label(n) for n in CHANNEL_NAMES]
        duration = f.getFileDuration()
        emg = np.stack([f.readSignal(c) for c in range(f.signals_in_file)])
    assert 1.5 <= duration <= 10.0  # [s] whole 1-s records over the ~2 s run
    assert float(np.std(emg[:, :FS])) > 0.0, "the virtual patient's EMG is not flat"
    assert _exports(session_factory, sid) == [("dr_ada", {"format": "edf"})]
    # the same session's printable report, one click away
    with page.expect_download() as download:
        page.get_by_role("button", name="Print session report").click()
    report = artifacts_dir / download.value.suggested_filename
    download.value.save_as(report)
    assert report.name == f"myoreach_session_{sid}_report.pdf"
    assert f"Training session #{sid}: P-600" in PdfReader(report).pages[0].extract_text()
    page.get_by_text(f"Report {report.name} ready").wait_for()
