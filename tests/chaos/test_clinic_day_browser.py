"""A clinician's morning on ``myoreach up`` in a real browser (Debian's Chromium through
Playwright): two sessions in a row with a Stop during pass 2, the e-stop's red banner on
every tab and on the patient screen, a reset that moves nothing, and the "degraded" banner
while a crashed process is restarted."""

from __future__ import annotations

import os
import re
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from .conftest import PASSWORD, UpStation, until

pytestmark = [pytest.mark.slow, pytest.mark.browser]

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
CURSOR = re.compile(r"Cursor x = ([+-]\d\.\d+) m, y = ([+-]\d\.\d+) m")


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} not found: apt-get install -y chromium chromium-driver")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def field(page, label: str):  # type: ignore[no-untyped-def]
    return page.locator(f"xpath=//label[normalize-space()='{label}']/following::input[1]").first


def choose(page, label: str, option: str) -> None:  # type: ignore[no-untyped-def]
    field(page, label).click()
    page.get_by_role("option", name=option).click()


def open_session_tab(browser, st: UpStation):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.set_default_timeout(90_000)
    page = context.new_page()
    page.goto(st.dashboard_url)
    field(page, "Username").fill("dr.chaos")
    field(page, "Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("button", name="Log out").wait_for()
    for button in page.locator(".mantine-Notification-closeButton").all():
        button.click()
    choose(page, "Patient", "VIRTUAL-1")
    page.get_by_role("button", name="Open patient").click()
    page.get_by_text("Patient VIRTUAL-1").first.wait_for()
    page.get_by_role("tab", name="Session").click()
    return page


def cursor(page) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    m = CURSOR.search(page.get_by_text("Cursor x =").inner_text())
    assert m is not None
    return float(m.group(1)), float(m.group(2))


def test_two_sessions_with_a_stop_in_pass_2_then_estop_banner_reset_and_degraded(
    fresh_login: UpStation, browser, tmp_path: Path
) -> None:
    st = fresh_login
    artifacts = Path(__file__).resolve().parents[2] / "test-artifacts" / "chaos"
    artifacts.mkdir(parents=True, exist_ok=True)
    page = open_session_tab(browser, st)
    choose(page, "Path", "co-ptp")  # long passes: a headless software-GL page reacts slowly
    field(page, "Passes").fill("3")
    field(page, "Passes").press("Tab")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    # the controls follow the session: the plan is locked while it runs
    assert page.get_by_role("button", name="Start session").is_disabled()
    assert page.get_by_role("button", name="Move arm to centre").is_disabled()
    assert not page.get_by_role("button", name="Stop session").is_disabled()
    sid = max(st.watcher.session)
    page.get_by_text("Pass metrics").wait_for()  # pass 1 ended: its stored metrics are shown
    page.get_by_text(re.compile(r"pass 2 of 3")).wait_for()
    until(lambda: (s := st.watcher.session.get(sid)) and s.trial == 1
          and s.trial_status == "running" and s.progress > 0.15, 120,
          "pass 2 does not run")  # fmt: skip
    stop = page.get_by_role("button", name="Stop session")
    assert stop.is_enabled()
    stop.click(force=True)  # a real click; Playwright's stability polling takes seconds here
    page.get_by_text("Session: finished").wait_for()
    page.screenshot(path=artifacts / "01_stopped_in_pass_2.png")
    page.get_by_text("Pass metrics (stopped)").wait_for()
    trials = st.trials(sid)
    assert [(t["index"], t["status"]) for t in trials] == [(0, "completed"), (1, "stopped")]
    assert st.session_row(sid)["status"] == "stopped"

    # the second session of the morning, right after: closed loop, one pass to its end
    choose(page, "Exercise", "patient moves with the robot (closed loop)")
    choose(page, "Path", "circle")
    field(page, "Passes").fill("1")
    field(page, "Passes").press("Tab")
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    sid2 = until(lambda: max(st.watcher.session) if max(st.watcher.session) > sid else None,
                 30, "the second session did not start")  # fmt: skip
    page.get_by_text("Session: finished").wait_for(timeout=150_000)
    assert st.session_row(sid2)["status"] == "completed"
    assert [t["status"] for t in st.trials(sid2)] == ["completed"]
    # the new session's stored metrics replace the last session's, next to the previous
    # mean of the completed passes of the same path and mode only
    page.get_by_text("(circle, closed-loop)").wait_for()
    page.get_by_text(re.compile(r"Previous mean \(n=\d+\)")).wait_for()

    # an e-stop from one tab: a red banner on every tab and on the patient screen
    other = open_session_tab(browser, st)
    screen = other.context.new_page()
    screen.goto(st.patient_screen_url)
    page.get_by_role("button", name="EMERGENCY STOP", exact=True).click()
    for p in (page, other):
        p.get_by_text("EMERGENCY STOP LATCHED").wait_for()
    screen.get_by_text("STOPPED", exact=True).wait_for()  # a red banner, not dismissable
    page.screenshot(path=artifacts / "02_estop_banner.png")
    assert page.get_by_role("button", name="Start session").is_disabled()
    before = cursor(page)
    page.get_by_role("button", name="Reset emergency stop").click()
    page.get_by_text("EMERGENCY STOP LATCHED").wait_for(state="detached")
    other.get_by_text("EMERGENCY STOP LATCHED").wait_for(state="detached")
    screen.get_by_text("STOPPED", exact=True).wait_for(state="detached")
    assert cursor(page) == pytest.approx(before, abs=1e-3)  # the reset moved nothing

    # a crashed host: the tabs say the station is degraded until it is back
    restarts = st.restarts("host")
    os.kill(st.pid("host"), signal.SIGKILL)
    page.get_by_text(re.compile(r"Station degraded")).wait_for()
    page.screenshot(path=artifacts / "03_degraded_banner.png")
    until(lambda: st.restarts("host") == restarts + 1, 60, "the host was not restarted")
    st.wait_ok()
    page.get_by_text(re.compile(r"Station degraded")).wait_for(state="detached", timeout=60_000)
    other.context.close()
    page.context.close()
