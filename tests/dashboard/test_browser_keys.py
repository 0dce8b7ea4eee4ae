"""The browser-side script in headless Chromium: arrow keys steer, the password is masked.

The keys are pressed with Playwright's keyboard (real key events in the page); what is
checked is what the station got (the runner's manual intent, the station's intent) and where
the cursor went on the clinician's read-out.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.browser_script import browser_script_html
from myoreach_dashboard.records import PatientInput

from .conftest import CLINICIAN_ID, CONSENT
from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    choose,
    cursor,
    dismiss_notifications,
    field,
    log_in,
    new_page,  # noqa: F401
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _wait(predicate: Callable[[], bool], what: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def _hold(page, keys: tuple[str, ...], dash: DashboardApp, intent: int, metres: float,  # type: ignore[no-untyped-def]
          readout=None) -> None:
    """Hold ``keys`` on ``page`` until the handle has gone ``metres`` [m] from where it was
    when the station got ``intent``; it must get ``intent`` while held and rest after they
    are released (shown on ``readout``, the clinician's page; default ``page``).

    Distance, not a held time: on a busy machine a second of wall clock may be a few hundred
    milliseconds of simulation, and the first of them are spent turning the arm's momentum.
    """
    for k in keys:
        page.keyboard.down(k)
    _wait(lambda: dash.runner.manual_intent == intent, f"{keys} did not set intent {intent}")
    _wait(
        lambda: dash.station.state().intent == intent,
        f"the station did not get {intent}: {dash.runner.status} {dash.station.state()}",
    )
    origin = dash.station.state().handle_xy.copy()
    _wait(
        lambda: float(np.hypot(*(dash.station.state().handle_xy - origin))) >= metres,
        f"{keys} held: the handle did not go {metres} m from {origin}",
        timeout=30.0,
    )
    for k in keys:
        page.keyboard.up(k)
    _wait(lambda: dash.runner.manual_intent == 0, f"releasing {keys} did not rest")
    _wait(lambda: dash.station.state().intent == 0, "the station did not rest")
    _wait_still(page if readout is None else readout, dash)


def _wait_still(page, dash: DashboardApp) -> None:
    """Wait until the arm has stopped and the read-out (10 Hz) shows where it stopped."""

    def settled() -> bool:
        a = dash.station.state().handle_xy.copy()
        time.sleep(0.2)
        b = dash.station.state().handle_xy
        shown = np.array(cursor(page))
        return bool(np.hypot(*(b - a)) < 1e-4 and np.all(np.abs(shown - b) <= 6e-4))

    _wait(settled, "the arm did not come to rest on the read-out", timeout=30.0)


def test_script_html_escapes_the_handler() -> None:
    """The script sits in one attribute: quotes are escaped, the labels and ids embedded."""
    out = browser_script_html(["abc-123"])
    assert out.startswith('<img src="data:," alt="" style="display:none" data-masked="')
    assert out.count('"') == 10  # five attributes; the script's own quotes are &quot;
    assert "&quot;3 \\u2192&quot;" in out and "&quot;abc-123&quot;" in out  # JSON, ASCII
    # the handler is one text whatever the ids (the page's CSP allows it by its hash)
    assert out.split("onerror=")[1] == browser_script_html(["x", "y"]).split("onerror=")[1]


def test_masked_password_and_arrow_keys_steer_the_station(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    app.records.create_patient(PatientInput(code="P-400"), consent=CONSENT, creator_id=CLINICIAN_ID)
    page = new_page()
    log_in(page, app.url, password="wrong")
    page.get_by_text("Invalid username or password.").wait_for()
    # the failed attempt cleared the field from Python (a React re-render): still masked
    assert field(page, "Password").get_attribute("type") == "password"
    assert field(page, "Password").input_value() == ""
    assert field(page, "Username").get_attribute("type") != "password"
    log_in(page, app.url)  # a new page load: a new log-in form, masked as well, and it works
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    choose(page, "Patient", "P-400")
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text("Patient P-400").first.wait_for()
    page.keyboard.press("ArrowRight")  # Patients tab: no steering buttons on screen
    page.get_by_role("tab", name="Session").click()
    choose(page, "Who steers", "you, with the arrow buttons")
    choose(page, "Path", "sine2")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    assert app.runner.manual_intent == 0

    # the plan cannot change mid-session: its fields are disabled (a key cannot reach them)
    assert field(page, "Passes").is_disabled()
    assert page.get_by_role("button", name="Start session").is_disabled()

    page.mouse.click(200, 600)  # focus on the 3D view, whose camera also listens to arrows
    (client,) = app.server.get_clients().values()  # type: ignore[union-attr]
    camera = tuple(client.camera.position)
    _wait_still(page, app)
    start = cursor(page)
    _hold(page, ("ArrowRight",), app, intent=3, metres=0.06)
    right = cursor(page)
    assert right[0] > start[0] + 0.04 and right[1] == pytest.approx(start[1], abs=5e-3)
    assert tuple(client.camera.position) == pytest.approx(camera), "the camera moved too"

    _hold(page, ("ArrowUp", "ArrowLeft"), app, intent=8, metres=0.08)
    diagonal = cursor(page)
    dx, dy = diagonal[0] - right[0], diagonal[1] - right[1]
    assert dx < -0.02 and dy > 0.02, (right, diagonal)  # forward-left (the arm is not isotropic)
    page.screenshot(path=artifacts_dir / "20_arrow_keys.png")

    # Space rests while an arrow is still held; the later key-up changes nothing
    page.keyboard.down("ArrowDown")
    _wait(lambda: app.runner.manual_intent == 5, "ArrowDown did not set intent 5")
    page.keyboard.press(" ")
    _wait(lambda: app.runner.manual_intent == 0, "Space did not rest")
    page.keyboard.up("ArrowDown")
    time.sleep(0.3)
    assert app.runner.manual_intent == 0

    page.get_by_role("button", name="Stop session").click()
    page.get_by_text("Session: finished").wait_for()


def test_the_arrow_keys_steer_on_the_patient_screen_only_while_a_person_steers(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    """The patient screen's panel opens with the steering buttons while a session runs in
    which a person steers; its arrow keys then steer like the dashboard's. Before that
    session, with the virtual patient steering, and after it, a key moves nothing."""
    app.records.create_patient(PatientInput(code="P-401"), consent=CONSENT, creator_id=CLINICIAN_ID)
    screen = app.patient_screen
    assert screen is not None
    patient = new_page()
    patient.goto(app.patient_screen_url)
    _wait(lambda: len(screen._steer) >= 1, "the patient screen did not connect", 60)
    patient.mouse.click(500, 400)
    patient.keyboard.press("ArrowRight")  # no session: nothing to steer, nothing taken
    time.sleep(0.3)
    assert screen.steer_clicks == 0 and not screen.steering

    page = new_page()
    log_in(page, app.url)
    page.get_by_role("button", name="Log out").wait_for()
    dismiss_notifications(page)
    choose(page, "Patient", "P-401")
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text("Patient P-401").first.wait_for()
    page.get_by_role("tab", name="Session").click()
    choose(page, "Who steers", "virtual patient")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    patient.keyboard.press("ArrowRight")  # the virtual patient steers: the panel stays shut
    time.sleep(0.3)
    assert screen.steer_clicks == 0 and not screen.steering
    page.get_by_role("button", name="Stop session").click()
    page.get_by_text("Session: finished").wait_for()

    choose(page, "Who steers", "you, with the arrow buttons")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    patient.get_by_role("button", name="3 →").wait_for(timeout=60_000)  # the panel opened
    patient.mouse.click(500, 400)  # focus on the patient's view
    _wait_still(page, app)
    start = app.station.state().handle_xy.copy()
    _hold(patient, ("ArrowRight",), app, intent=3, metres=0.05, readout=page)
    moved = app.station.state().handle_xy - start
    assert moved[0] > 0.04 and abs(moved[1]) < 0.01, moved
    patient.screenshot(path=artifacts_dir / "21_patient_screen_keys.png")
    page.get_by_role("button", name="Stop session").click()
    page.get_by_text("Session: finished").wait_for()
    _wait(lambda: not screen.steering, "the panel stayed open after the session")
    clicks = screen.steer_clicks
    patient.keyboard.press("ArrowLeft")
    time.sleep(0.3)
    assert screen.steer_clicks == clicks and app.runner.manual_intent == 0
