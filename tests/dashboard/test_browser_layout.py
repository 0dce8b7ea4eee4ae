"""The dashboard at a small clinic screen (1024×768) and a large one (1920×1080), in
headless Chromium: the control panel leaves the robot in view. Screenshots of both go to
``test-artifacts/dashboard/``."""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from myoreach_dashboard.app import DashboardApp

from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    dismiss_notifications,
    log_in,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def robot_pixels(png: bytes, left_of: float) -> int:
    """Pixels of the UR5's bluish-grey finish left of ``left_of`` [px] (the panel's edge)."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)[:, : int(left_of)]
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((b - r > 8) & (b > 150) & (r > 120) & (np.abs(r - g) < 12)).sum())


@pytest.mark.parametrize("size", [(1024, 768), (1920, 1080)], ids=["1024x768", "1920x1080"])
def test_the_control_panel_leaves_the_robot_in_view(
    app: DashboardApp,  # noqa: F811
    chromium,
    artifacts_dir: Path,
    size: tuple[int, int],
) -> None:
    width, height = size
    context = chromium.new_context(viewport={"width": width, "height": height})
    context.set_default_timeout(60_000)
    try:
        page = context.new_page()
        log_in(page, app.url)
        logout = page.get_by_role("button", name="Log out")
        logout.wait_for()
        dismiss_notifications(page)
        box = logout.bounding_box()
        assert box is not None
        edge = box["x"] - 20  # the panel's left edge, less its margin
        # The arm's size on screen grows with the screen's height squared (a fixed vertical
        # field of view): all of it in view is 0.047 height² (28,000 px at 1024×768, 55,000
        # at 1920×1080); the old view, whose panel covered the arm's base at 1024×768,
        # left 0.027 height² (15,700 px). Its meshes load after the page: wait for them
        need = 0.04 * height**2
        deadline = time.monotonic() + 60.0
        while (seen := robot_pixels(page.screenshot(), edge)) <= need:
            assert time.monotonic() < deadline, f"{seen} px of the arm in view, not > {need:.0f}"
            time.sleep(0.5)
        page.screenshot(path=artifacts_dir / f"layout_{width}x{height}.png")
        print(f"{width}x{height}: panel from x = {box['x']:.0f} px, robot pixels in view {seen}")
    finally:
        context.close()
