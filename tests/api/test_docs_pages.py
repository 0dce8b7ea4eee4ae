"""The API's documentation pages work offline and under a content security policy: checked
in headless Chromium with every request that leaves the server refused."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from .conftest import LiveServer

CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """Headless Debian Chromium (Playwright); FAILS (never skips) when it is missing."""
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} not found: apt-get install -y chromium chromium-driver")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield b
        b.close()


def test_every_response_has_a_policy_and_the_pages_load_nothing_from_elsewhere(
    live: LiveServer,
) -> None:
    with live.client() as c:
        api = c.get("/api/v1/health")
        assert "default-src 'none'" in api.headers["content-security-policy"]
        for page in ("/docs", "/redoc", "/docs/oauth2-redirect"):
            r = c.get(page)
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
            policy = r.headers["content-security-policy"]
            (nonce,) = re.findall(r"'nonce-([A-Za-z0-9_-]+)'", policy)
            scripts = re.findall(r"<script[^>]*>", r.text)
            assert scripts and all(f'nonce="{nonce}"' in s for s in scripts), scripts
            assert "cdn" not in r.text and "https://" not in r.text.replace(
                "https://github.com", ""
            ), page  # fmt: skip
            for asset in re.findall(r'(?:src|href)="(/docs-static/[^"]+)"', r.text):
                a = c.get(asset)
                assert a.status_code == 200 and len(a.content) > 1000, asset
                assert a.headers["x-content-type-options"] == "nosniff"
        second = c.get("/docs").headers["content-security-policy"]
    assert second != policy  # a fresh nonce per page


@pytest.mark.browser
def test_swagger_ui_and_redoc_render_offline_in_a_browser(live: LiveServer, browser) -> None:
    context = browser.new_context()
    outside: list[str] = []

    def only_this_server(route) -> None:  # the station PC has no internet
        if route.request.url.startswith(live.url):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    context.route("**/*", only_this_server)
    page = context.new_page()
    violations: list[str] = []
    page.on(
        "console", lambda m: violations.append(m.text) if "Content Security" in m.text else None
    )
    try:
        page.goto(f"{live.url}/docs")
        page.get_by_text("/api/v1/auth/token").first.wait_for(timeout=60_000)
        page.get_by_role("button", name="Authorize").wait_for()
        page.goto(f"{live.url}/redoc")
        page.get_by_text("Patients, sessions, metrics").first.wait_for(timeout=60_000)
        page.get_by_text("/api/v1/users").first.wait_for()
    finally:
        context.close()
    assert not outside, outside
    # ReDoc's bundle shows a "by Redocly" logo from its CDN: the policy blocks that, and only that
    assert all("img-src" in v and "cdn.redoc.ly" in v for v in violations), violations
