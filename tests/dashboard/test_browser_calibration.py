"""The calibration wizard's MVC step in headless Chromium: record, skip and redo muscles; the
per-channel MVC is stored (real SQLite file) and shown per muscle. Screenshot to
``test-artifacts/dashboard/``."""

from __future__ import annotations

import re
import threading
from pathlib import Path

import numpy as np
import pytest
import viser
from sqlalchemy import select

from myoreach.channels import CHANNEL_NAMES
from myoreach.recording import load_recording
from myoreach.storage import Calibration, RecordingRow
from myoreach_dashboard.calibration_panel import CalibrationPanel
from myoreach_dashboard.records import PatientInput, PatientRecords

from .conftest import CLINICIAN_ID, CONSENT, free_port
from .test_browser import _app, chain_moves_right, choose, new_page, open_patient
from .test_calibration_relay import live_sensor, relay_station

pytestmark = [pytest.mark.browser, pytest.mark.slow]

__all__ = ["live_sensor", "new_page", "relay_station"]  # the fixtures, reused


#: Muscles recorded in the walk; the others are skipped.
RECORDED = ("latissimus_dorsi", "biceps_brachii", "brachialis", "middle_deltoid")


def _label(muscle: str) -> str:
    return muscle.replace("_", " ")


def mvc_step_of_one_muscle(page) -> None:
    """The MVC step with the first muscle recorded and the 10 others skipped, until stored."""
    page.get_by_role("button", name="Start MVC step").click()
    page.get_by_role("button", name="Record latissimus dorsi").click()
    page.get_by_text(re.compile(r"Recorded latissimus dorsi \(contraction")).wait_for()
    for m in CHANNEL_NAMES[1:]:
        page.get_by_role("button", name="Skip muscle").click()
        page.get_by_text(f"Skipped {_label(m)}").wait_for()
    page.get_by_text(re.compile(r"Saved MVC calibration #\d+ \(1 trials\)")).wait_for()


def test_mvc_step_records_skips_redoes_and_stores(
    db_url: str, tmp_path: Path, new_page, artifacts_dir: Path, grid: object
) -> None:
    app = _app(db_url, tmp_path, grid, calibration_speedup=5.0)
    try:
        pid = app.records.create_patient(
            PatientInput(code="P-MVC"), consent=CONSENT, creator_id=CLINICIAN_ID
        ).id
        page = new_page()
        open_patient(page, app.url, "P-MVC")
        page.get_by_role("tab", name="Calibration").click()
        page.get_by_text("No MVC calibration stored for this patient.").wait_for()
        page.get_by_role("button", name="Start MVC step").click()
        page.get_by_text("MVC step started").wait_for()
        for i, m in enumerate(CHANNEL_NAMES):
            if m not in RECORDED:  # skipped: a click each, keeps the test short
                page.get_by_role("button", name="Skip muscle").click()
                page.get_by_text(f"Skipped {_label(m)}").wait_for()
                continue
            page.get_by_role("button", name=f"Record {_label(m)}").click()
            if i == 0:  # the cue names the muscle and the manoeuvre, with its countdown
                page.get_by_text(re.compile(r"latissimus dorsi — (get ready|CONTRACT)")).wait_for()
                page.screenshot(path=artifacts_dir / "12_calibration_mvc_cue.png")
            page.get_by_text(re.compile(rf"Recorded {_label(m)} \(contraction")).wait_for()
        page.get_by_text(re.compile(r"Saved MVC calibration #\d+ \(4 trials\)")).wait_for()
        page.get_by_role("cell", name=re.compile(r"\(estimated\)")).first.wait_for()
        # redo the biceps: saved again as a new calibration
        choose(page, "Redo muscle", "biceps_brachii")
        page.get_by_role("button", name="Redo", exact=True).click()
        page.get_by_role("button", name="Record biceps brachii").click()
        page.get_by_text(re.compile(r"Saved MVC calibration #\d+ \(4 trials\)")).wait_for()
        page.get_by_role("cell", name="biceps brachii").wait_for()
        page.screenshot(path=artifacts_dir / "13_calibration_mvc_stored.png", full_page=True)
        with app.session_factory() as db:
            cals = db.scalars(select(Calibration).where(Calibration.patient_id == pid)).all()
            assert len(cals) == 2 and all(len(c.mvc) == 11 for c in cals)
            kinds = db.scalars(select(RecordingRow.kind)).all()
            assert kinds == ["mvc"] * 8
        # the protocol shows the patient's activity in % of the stored MVC
        page.get_by_role("button", name="Start protocol").click()
        page.get_by_text(re.compile(r"Muscles now: .* \d+ %MVC")).wait_for()
        page.get_by_role("button", name="Stop protocol").click()
        # stopping midway stores nothing more
        page.get_by_role("button", name="Start MVC step").click()
        page.get_by_role("button", name="Record latissimus dorsi").click()
        page.get_by_role("button", name="Stop MVC step").click()
        page.get_by_text("MVC step stopped; nothing saved.").wait_for()
        # outside the step the tab shows the patient's stored calibration
        page.get_by_text(re.compile(r"Stored MVC calibration #\d+ \(")).wait_for()
        with app.session_factory() as db:
            assert len(db.scalars(select(Calibration)).all()) == 2
        assert not app.loop_errors, list(app.loop_errors)
    finally:
        app.stop()


def test_wizard_trains_on_the_mvc_step_and_the_chain_uses_it(
    db_url: str, tmp_path: Path, new_page, artifacts_dir: Path, grid: object
) -> None:
    """MVC step (one muscle recorded, the others skipped), protocol, training: the model
    takes fractions of that MVC (its registry row says so), the results name the calibration,
    and being the patient through the chain (live windows divided by the MVC) moves the arm."""
    from myoreach_models.datasets.mvc_normalisation import MVC_KEY

    app = _app(db_url, tmp_path, grid, calibration_speedup=20.0)
    try:
        pid = app.records.create_patient(
            PatientInput(code="P-NORM"), consent=CONSENT, creator_id=CLINICIAN_ID
        ).id
        page = new_page()
        open_patient(page, app.url, "P-NORM")
        page.get_by_role("tab", name="Calibration").click()
        mvc_step_of_one_muscle(page)
        with app.session_factory() as db:
            cal = db.scalars(select(Calibration).where(Calibration.patient_id == pid)).one()
        # the 10 skipped muscles are stored as estimated, and the results line says so
        assert cal.estimated_channels == list(CHANNEL_NAMES[1:])
        page.get_by_role("button", name="Start protocol").click()
        page.get_by_text(re.compile(r"Saved protocol_M_10N_.*\.npz")).wait_for()
        page.get_by_role("button", name="Train models (L/M/R)").click()
        page.get_by_text(
            re.compile(
                rf"Region M: divided by the MVC step \(calibration {cal.id}; estimated, not "
                rf"measured: {', '.join(sorted(map(_label, CHANNEL_NAMES[1:])))} "
                r"\(their %MVC reads high\)\)"
            )
        ).wait_for()
        page.get_by_text(
            re.compile(r"Registered for the live host \(active\): M: model")
        ).wait_for()
        page.screenshot(path=artifacts_dir / "15_calibration_trained_mvc.png", full_page=True)
        (row,) = app.registry.rows(pid)
        assert row.region == "M" and row.active
        assert app.registry.spec(row.id).preprocessing[MVC_KEY] is True
        # be the patient through the chain: the wizard's model on windows divided by the MVC
        start, moved = chain_moves_right(page)
        assert moved[0] > start[0] + 0.04, (start, moved)
        page.get_by_role("button", name="Stop session").click()
        page.get_by_text("Session: finished").wait_for()
        assert not app.loop_errors, list(app.loop_errors)
    finally:
        app.stop()


def test_relay_mode_panel_records_the_station_sensor(
    relay_station, session_factory, tmp_path: Path, new_page, artifacts_dir: Path, grid
) -> None:
    """The calibration tab given the RelayStation (as the app in relay mode should give it):
    an MVC trial and the protocol are performed by the station's sensor process and recorded
    from the relay (real relay, robot and virtual-patient processes)."""
    records = PatientRecords(session_factory)
    pid = records.create_patient(
        PatientInput(code="P-RELAY-CAL"), consent=CONSENT, creator_id=CLINICIAN_ID
    ).id
    panels: list[CalibrationPanel] = []
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)

    def connect(client: viser.ClientHandle) -> None:
        panels.append(
            CalibrationPanel(
                client, records, lambda: pid, tmp_path / "recordings", 50.0, 10.0,
                lambda: None, grid, station=relay_station,
            )
        )  # fmt: skip

    server.on_client_connect(connect)
    stop = threading.Event()

    def refresh() -> None:  # what the app's UI loop does at 10 Hz
        while not stop.wait(0.1):
            for panel in list(panels):
                panel.update()

    ui = threading.Thread(target=refresh, daemon=True)
    ui.start()
    try:
        page = new_page()
        page.goto(f"http://127.0.0.1:{server.get_port()}/")
        page.get_by_text("Relay mode: the station's patient performs the cues.").wait_for()
        mvc_step_of_one_muscle(page)
        page.get_by_role("button", name="Start protocol").click()
        page.get_by_text(re.compile(r"push 10 N — \d s")).wait_for()
        page.get_by_text(re.compile(r"EMG quality")).first.wait_for()
        page.screenshot(path=artifacts_dir / "14_calibration_relay_protocol.png")
        page.get_by_text(re.compile(r"Saved protocol_M_10N_.*\.npz")).wait_for()
        (path,) = (tmp_path / "recordings").rglob("protocol_M_10N_*.npz")
        rec = load_recording(path)
        phases = rec.label.reshape(17, -1)  # 0.5 s phases (speedup 10)
        assert phases.shape[1] == 1000 and np.all(phases == phases[:, :1])
        assert phases[:, 0].tolist() == [0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0]
        with session_factory() as db:
            assert len(db.scalars(select(Calibration)).all()) == 1
            kinds = sorted(db.scalars(select(RecordingRow.kind)).all())
            assert kinds == ["mvc", "protocol"]
    finally:
        stop.set()
        ui.join(2)
        server.stop()
