"""The patient screen in headless Chromium: its view stays the top view whatever the keys
or the mouse do, and the target of a calibration cue shows in green with plain words."""

from __future__ import annotations

import io
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from myoreach.tasks import WORKSPACE_CENTER
from myoreach_dashboard.patient_screen import CAMERA_HEIGHT, CAMERA_TOLERANCE, PatientScreen
from myoreach_dashboard.patient_view import HIGHLIGHT_COLOR
from myoreach_dashboard.protocol_cues import Cue, patient_instruction

from .conftest import free_port

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _wait(predicate: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_the_instruction_names_what_to_do_and_which_target() -> None:
    assert patient_instruction(Cue(3, 3, 4.2, 10.0, False)) == (
        "Push towards the green dot (10 N) - 4 s",
        3,
    )
    assert patient_instruction(Cue(2, 0, 2.0, 0.0, False)) == ("Relax your arm - 2 s", None)
    assert patient_instruction(Cue(16, 0, 0.0, 0.0, True))[1] is None


@pytest.fixture
def screen() -> Iterator[PatientScreen]:
    s = PatientScreen("127.0.0.1", free_port())
    yield s
    s.stop()


def _green_pixels(page) -> int:  # type: ignore[no-untyped-def]
    """Pixels of the screenshot within 40 of the highlight colour in every channel."""
    rgb = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)
    return int(np.all(np.abs(rgb - np.array(HIGHLIGHT_COLOR)) < 40, axis=2).sum())


def test_the_view_stays_on_top_and_the_cued_target_turns_green(
    screen: PatientScreen, chromium, artifacts_dir: Path
) -> None:
    context = chromium.new_context(viewport={"width": 1024, "height": 768})
    context.set_default_timeout(60_000)
    try:
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{screen.port}/")
        _wait(lambda: len(screen.server.get_clients()) == 1, "the page did not connect")
        (client,) = screen.server.get_clients().values()
        centre = (*map(float, WORKSPACE_CENTER), CAMERA_HEIGHT)

        def on_top() -> bool:
            return bool(np.max(np.abs(client.camera.position - centre)) <= CAMERA_TOLERANCE)

        _wait(on_top, "the page did not start on the top view")
        # turn the view: drag across the canvas, scroll, press the keys that orbit
        page.mouse.move(500, 400)
        page.mouse.down()
        page.mouse.move(700, 250, steps=12)
        page.mouse.up()
        page.mouse.wheel(0, -400)
        for key in ("ArrowLeft", "ArrowUp", "ArrowLeft"):
            page.keyboard.press(key)
        _wait(lambda: screen.camera_resets >= 1, "the turned view was never put back")
        _wait(on_top, f"the view stays turned: {client.camera.position}")
        time.sleep(0.5)
        assert on_top(), client.camera.position  # and stays there

        # a cue to push right (target 3): its dot turns green, the line says so
        before = _green_pixels(page)  # a few anti-aliased edge pixels at most
        assert before < 50, before
        message, target = patient_instruction(Cue(5, 3, 4.0, 10.0, False))
        screen.update(None, np.asarray(WORKSPACE_CENTER, dtype=float), [], message, target)
        assert screen.banner.text == "Push towards the green dot (10 N) - 4 s"  # (3D text)
        _wait(lambda: _green_pixels(page) > before + 150, "the cued target is not green")
        page.screenshot(path=artifacts_dir / "patient_screen_cue.png")
        screen.update(None, np.asarray(WORKSPACE_CENTER, dtype=float), [], "Relax", None)
        _wait(lambda: _green_pixels(page) <= before + 10, "the target stayed green after the cue")
    finally:
        context.close()
