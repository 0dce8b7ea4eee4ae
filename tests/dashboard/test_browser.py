"""The dashboard in headless Chromium (Playwright, Debian's /usr/bin/chromium).

Each test starts the dashboard and the patient screen on free ports over a fresh migrated
SQLite file, and drives them as a clinician would. Screenshots go to
``test-artifacts/dashboard/``.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError
from playwright.sync_api import expect

from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.records import PatientInput
from myoreach_dashboard.settings import DashboardSettings
from myoreach_models.model_choice import STATION_ARCH

from .conftest import CLINICIAN, CLINICIAN_ID, CONSENT, free_port

pytestmark = [pytest.mark.browser, pytest.mark.slow]

VIEWPORT = {"width": 1280, "height": 800}
CURSOR = re.compile(r"Cursor x = ([+-]\d\.\d+) m, y = ([+-]\d\.\d+) m")


def _app(db_url: str, tmp_path: Path, grid: object, **kw: object) -> DashboardApp:
    settings = DashboardSettings(
        data_dir=tmp_path,
        database_url=db_url,
        dashboard_port=free_port(),
        patient_screen_port=free_port(),
        follower_speed=0.1,
        **kw,  # type: ignore[arg-type]
    )
    app = DashboardApp(settings, grid=grid)  # type: ignore[arg-type]
    app.start()
    return app


@pytest.fixture
def app(db_url: str, tmp_path: Path, grid: object) -> Iterator[DashboardApp]:
    a = _app(db_url, tmp_path, grid)
    yield a
    a.stop()
    assert not a.loop_errors, list(a.loop_errors)


@pytest.fixture
def new_page(chromium) -> Iterator:
    """Opens pages in a fresh browser context; closes them (and their 3D views) afterwards."""
    context = chromium.new_context(viewport=VIEWPORT)
    context.set_default_timeout(60_000)
    yield context.new_page
    context.close()


def field(page, label: str):
    """The input right after the GUI label ``label``."""
    return page.locator(f"xpath=//label[normalize-space()='{label}']/following::input[1]").first


def fill_synced(
    locator, value: str, server_value: Callable[[], str], timeout_s: float = 60.0
) -> None:  # type: ignore[no-untyped-def]
    """Fill ``locator`` with ``value`` and wait until the server holds it.

    viser's client sends GUI updates through one 50 ms throttle that keeps only the newest
    message: a second field filled, or a button clicked, within 50 ms replaces the first
    field's pending update, which then never reaches the server. Waiting for each value on
    the server makes the order certain at any load."""
    locator.fill(value)
    deadline = time.monotonic() + timeout_s
    while server_value() != value:
        assert time.monotonic() < deadline, f"the server never received {value!r}"
        time.sleep(0.02)


def _until(cond: Callable[[], object], what: str, timeout_s: float = 60.0) -> None:
    """Wait until ``cond()`` holds (a value the page sent has reached the server)."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def newest_tab(app: DashboardApp):  # type: ignore[no-untyped-def]
    """The state of the most recently opened logged-in tab."""
    tabs = [c for c in app.contexts() if c.own_password]
    assert tabs, "no logged-in tab"
    return max(tabs, key=lambda c: c.client.client_id)


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the dropdown ``label``. A click that lands while the panel is
    still re-rendering or a folder still opening leaves the list closed: click again (up to
    three times, each waiting 10 s for the list)."""
    wanted = page.get_by_role("option", name=option)
    for attempt in range(3):
        field(page, label).click()
        try:
            wanted.wait_for(timeout=10_000)
            break
        except PlaywrightTimeoutError:  # the list did not open
            if attempt == 2:
                raise
    wanted.click()


def dismiss_notifications(page) -> None:
    for button in page.locator(".mantine-Notification-closeButton").all():
        button.click()


def log_in(page, url: str, password: str = CLINICIAN[1]) -> None:
    page.goto(url)
    field(page, "Username").fill(CLINICIAN[0])
    field(page, "Password").fill(password)
    page.get_by_role("button", name="Log in").click()


def cursor(page) -> tuple[float, float]:
    m = CURSOR.search(page.get_by_text("Cursor x =").inner_text())
    assert m is not None
    return float(m.group(1)), float(m.group(2))


def wait_until_moved(page, start: tuple[float, float], timeout: float = 10.0) -> None:
    """Poll the cursor read-out until it differs from ``start``."""
    deadline = time.monotonic() + timeout
    while cursor(page) == start:
        assert time.monotonic() < deadline, f"the cursor does not move from {start}"
        time.sleep(0.2)


def open_patient(page, url: str, code: str) -> None:
    """Log in on a fresh page and open patient ``code``."""
    log_in(page, url)
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    choose(page, "Patient", code)
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text(f"Patient {code}").first.wait_for()


def chain_moves_right(page) -> tuple[tuple[float, float], tuple[float, float]]:
    """Be the patient through the EMG chain: hold "3 →" for ~1.5 s after the arm starts,
    then rest; returns the cursor (x, y) [m] before and after."""
    page.get_by_role("tab", name="Session").click()
    choose(page, "Who steers", "you, through the EMG classifier")
    choose(page, "Path", "co-ptp")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    time.sleep(0.5)
    start = cursor(page)
    page.get_by_role("button", name="3 →").click()
    wait_until_moved(page, start)
    time.sleep(1.5)
    page.get_by_role("button", name="0 rest").click()
    time.sleep(0.5)
    return start, cursor(page)


def patient_reads(app: DashboardApp) -> int:
    """Reads of patient data the audit log holds for the test's clinician."""
    from sqlalchemy import func, select

    from myoreach.storage import AuditEntry

    with app.session_factory() as db:
        return int(
            db.scalar(
                select(func.count())
                .select_from(AuditEntry)
                .where(AuditEntry.actor == CLINICIAN[0], AuditEntry.action == "patient_read")
            )
            or 0
        )


def joints(page) -> str:
    return page.get_by_text("Joints q [rad]").inner_text()


def test_login_session_metrics_patient_screen_and_emergency_stop(
    app: DashboardApp, new_page, artifacts_dir: Path
) -> None:
    app.records.create_patient(
        PatientInput(code="HIDDEN-007"), consent=CONSENT, creator_id=CLINICIAN_ID
    )
    page = new_page()
    page.goto(app.url)
    page.get_by_role("button", name="Log in").wait_for()
    dismiss_notifications(page)
    # Before log-in: the form and the emergency stop, nothing of a patient.
    assert page.get_by_role("button", name="EMERGENCY STOP", exact=True).is_visible()
    assert "HIDDEN-007" not in page.content()
    assert page.get_by_role("tab", name="Patients").count() == 0
    page.screenshot(path=artifacts_dir / "01_login.png")

    log_in(page, app.url, password="wrong")
    page.get_by_text("Invalid username or password.").wait_for()
    assert page.get_by_role("tab", name="Patients").count() == 0

    log_in(page, app.url)
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    page.get_by_text("HIDDEN-007").first.wait_for()  # the list shows after log-in

    field(page, "Code").fill("P-100")
    field(page, "Age [years]").fill("57")
    field(page, "Diagnosis").fill("stroke")
    field(page, "Treatment consent given on").fill("2026-12-01")  # sessions need a consent
    field(page, "Consent covers exporting their data").check()  # the export below needs it
    _until(lambda: newest_tab(app).patients.consent_export.value, "the tick did not arrive")
    choose(page, "Sex", "female")
    page.get_by_role("button", name="Create patient").click()
    page.get_by_text("Created patient").wait_for()
    page.get_by_text("Patient P-100").first.wait_for()
    # the form starts the next patient from the defaults, not from P-100's sex
    expect(field(page, "Sex")).to_have_value("unknown", timeout=30_000)
    # notes and a clinical score, entered on the open patient
    page.get_by_text("Notes and clinical scores").click()
    panel = newest_tab(app).patients
    notes = page.locator("xpath=//label[normalize-space()='Patient notes']/following::textarea[1]")
    fill_synced(notes, "Tires after 20 minutes.", lambda: panel.notes.value)
    page.get_by_role("button", name="Save notes").click()
    page.get_by_text("Saved the notes of P-100").wait_for()
    fill_synced(field(page, "Score"), "38", lambda: panel.score_value.value)
    fill_synced(field(page, "Assessed on"), "2026-02-01", lambda: panel.score_date.value)
    page.get_by_role("button", name="Add score").click()
    page.get_by_text("Added FMA-UE 38 (2026-02-01) for P-100").wait_for()
    page.get_by_role("cell", name="FMA-UE").first.wait_for()  # in the patient's page
    page.screenshot(path=artifacts_dir / "02_patients.png")

    page.get_by_role("tab", name="Session").click()
    reads_before = patient_reads(app)
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    wait_until_moved(page, cursor(page))
    # the EMG plot's legend names the muscles in words, not in snake_case
    page.get_by_text("biceps brachii", exact=True).first.wait_for()
    page.screenshot(path=artifacts_dir / "03_session_running.png")

    screen = new_page()
    screen.goto(app.patient_screen_url)
    screen.wait_for_timeout(1500)
    dismiss_notifications(screen)
    assert "P-100" not in screen.content()
    screen.screenshot(path=artifacts_dir / "04_patient_screen.png")
    screen.close()

    page.get_by_text("Pass metrics").wait_for(timeout=90_000)
    # the comparison with the patient's earlier passes read them: audited as the clinician's
    assert patient_reads(app) > reads_before
    for label in (
        "Smoothness (λs)",
        "Staying on the path (λd)",
        "Path length ratio (λl)",
        "Movement smoothness (SPARC)",
    ):
        assert page.get_by_role("cell", name=label).count() == 1
    page.screenshot(path=artifacts_dir / "05_trial_metrics.png")

    # Patients tab: the finished session is listed; progress chart; one-click export.
    page.get_by_role("tab", name="Patients").click()
    page.get_by_text("Progress and export").click()
    page.get_by_role("cell", name="completed").first.wait_for()
    with page.expect_download() as download:
        page.get_by_role("button", name="Download session").click()
    saved = artifacts_dir / download.value.suggested_filename
    download.value.save_as(saved)
    assert saved.name.endswith(".csv") and saved.read_text().startswith("record,t,x")
    page.screenshot(path=artifacts_dir / "06_progress_export.png")
    page.get_by_role("tab", name="Session").click()

    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    time.sleep(0.5)
    page.get_by_role("button", name="EMERGENCY STOP", exact=True).click()
    page.get_by_text("EMERGENCY STOP", exact=True).last.wait_for()
    page.get_by_text("safety: EMERGENCY STOP").wait_for()
    # the joint angles are an engineering read-out: shown once asked for
    assert page.get_by_text("Joints q [rad]").count() == 0
    field(page, "Engineering read-outs").check()
    page.get_by_text("Joints q [rad]").wait_for()
    q_stopped, xy_stopped = joints(page), cursor(page)
    time.sleep(1.0)
    assert joints(page) == q_stopped and cursor(page) == xy_stopped, "the arm did not stop"
    page.screenshot(path=artifacts_dir / "07_emergency_stop.png")
    assert app.runner.status == "emergency_stop"
    assert app.station.state().safety == "emergency_stop"


def test_be_the_patient_with_on_screen_arrows(
    app: DashboardApp, new_page, artifacts_dir: Path
) -> None:
    app.records.create_patient(PatientInput(code="P-200"), consent=CONSENT, creator_id=CLINICIAN_ID)
    page = new_page()
    log_in(page, app.url)
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    choose(page, "Patient", "P-200")
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text("Patient P-200").first.wait_for()
    page.get_by_role("tab", name="Session").click()
    choose(page, "Who steers", "you, with the arrow buttons")
    # CO-PTP starts at the centre and goes forward first: a push to the right can never
    # finish the pass (which would hide the arrows) however late the browser clicks
    choose(page, "Path", "co-ptp")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    start = cursor(page)
    page.get_by_role("button", name="3 →").click()
    deadline = time.monotonic() + 60.0
    while (moved := cursor(page))[0] < start[0] + 0.04:  # events, not sleeps
        assert time.monotonic() < deadline, f"the cursor does not go right from {start}"
        time.sleep(0.1)
    assert moved[1] == pytest.approx(start[1], abs=5e-3)
    page.get_by_role("button", name="0 rest").click()
    page.get_by_text("Intent: 0 rest").wait_for()
    deadline = time.monotonic() + 60.0
    while True:  # at rest the cursor comes to a stop (read-outs 0.5 s apart agree)
        held = cursor(page)
        time.sleep(0.5)
        if cursor(page) == pytest.approx(held, abs=1e-3):
            break
        assert time.monotonic() < deadline, "the cursor does not stop at rest"
    page.screenshot(path=artifacts_dir / "08_be_the_patient.png")
    page.get_by_role("button", name="Stop session").click()
    page.get_by_text("Session: finished").wait_for()


def test_idle_tab_is_logged_out(db_url: str, tmp_path: Path, new_page, grid: object) -> None:
    app = _app(db_url, tmp_path, grid, idle_timeout_s=2.0)
    try:
        page = new_page()
        log_in(page, app.url)
        page.get_by_role("button", name="Log out").wait_for()
        page.get_by_text("Logged out after inactivity.").wait_for()
        assert page.get_by_role("tab", name="Patients").count() == 0
        assert page.get_by_role("button", name="Log in").is_visible()
    finally:
        app.stop()


def test_calibration_wizard_records_trains_and_drives_the_chain(
    db_url: str, tmp_path: Path, new_page, artifacts_dir: Path, grid: object
) -> None:
    """Record the protocol (virtual patient), train and register the model, then be the
    patient through the EMG chain: the on-screen arrow → the patient's sEMG → the host's
    pipeline (preprocessing, windows, the wizard's model, post-processing) → the arm."""
    # 5x: each 5 s phase shows for 1 s, so the page sees a push cue even when a loaded
    # machine slows the refresh (at 20x a phase lasts 0.25 s and could be stepped over)
    app = _app(db_url, tmp_path, grid, calibration_speedup=5.0)
    try:
        app.records.create_patient(
            PatientInput(code="P-300"), consent=CONSENT, creator_id=CLINICIAN_ID
        )
        page = new_page()
        open_patient(page, app.url, "P-300")
        page.get_by_role("tab", name="Calibration").click()
        page.get_by_text("Calibrating patient P-300").wait_for()  # the tab names whom
        page.get_by_role("button", name="Start protocol").click()
        page.get_by_text(re.compile(r"push 10 N — \d s")).wait_for()
        page.get_by_text(re.compile(r"EMG quality")).first.wait_for()
        page.screenshot(path=artifacts_dir / "09_calibration_cue.png")
        page.get_by_text(re.compile(r"Saved protocol_M_10N_.*\.npz")).wait_for()
        page.get_by_role("button", name="Train models (L/M/R)").click()
        # the recommended family, and the accuracy with its interval and the held-out count
        page.get_by_text(
            re.compile(
                rf"Region M \({re.escape(STATION_ARCH)}\): accuracy \d+\.\d % \(95 % interval "
                r"\d+\.\d–\d+\.\d %\) on \d+ held-out windows"
            )
        ).wait_for()
        assert page.get_by_role("cell", name="8 forward-left").count() == 1
        page.get_by_text(
            re.compile(r"Registered for the live host \(active\): M: model \d+")
        ).wait_for()
        page.screenshot(path=artifacts_dir / "10_calibration_trained.png")
        files = list((tmp_path / "recordings").rglob("protocol_M_10N_*.npz"))
        assert len(files) == 1
        rows = app.registry.rows()
        assert [(r.region, r.active) for r in rows] == [("M", True)]
        # be the patient through the chain, from the centre (region M)
        start, moved = chain_moves_right(page)
        assert moved[0] > start[0] + 0.04, (start, moved)
        page.screenshot(path=artifacts_dir / "11_chain_be_the_patient.png")
        page.get_by_role("button", name="Stop session").click()
        page.get_by_text("Session: finished").wait_for()
        assert not app.loop_errors, list(app.loop_errors)
    finally:
        app.stop()
