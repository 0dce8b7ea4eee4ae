"""The dashboard's and the patient screen's pages under their content security policy, in
headless Chromium: the dashboard works (log-in, the masked password, which is the one inline
handler the policy allows), markup that tries to run a script of its own does not run, and a
request for another host name (DNS rebinding) or a WebSocket from another site is refused."""

from __future__ import annotations

import httpx
import pytest
import websockets
from websockets import Subprotocol
from websockets.sync.client import connect

from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.page_security import STATIC_HEADERS, content_security_policy

from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    field,
    log_in,
    new_page,  # noqa: F401
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

#: Markup as a careless rendering of a patient field would put it on the page.
INJECTED = '<img src="data:," onerror="window.__injected = 1">'


def test_the_dashboard_runs_under_its_policy_and_an_injected_handler_does_not(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
) -> None:
    page = new_page()
    violations: list[str] = []
    page.on("console", lambda m: violations.append(m.text) if "Content Security" in m.text
            else None)  # fmt: skip
    page.on("pageerror", lambda e: violations.append(str(e)))  # a refused eval, say
    answer = page.goto(app.url)
    assert answer is not None
    headers = answer.headers
    assert headers["content-security-policy"] == content_security_policy()
    for name, value in STATIC_HEADERS:
        assert headers[name.lower()] == value
    log_in(page, app.url)
    page.get_by_role("button", name="Log out").wait_for()
    # the dashboard's own handler ran (it masks the password field of the log-in form) and
    # the page raised no violation while loading and logging in
    assert violations == [], violations
    page.get_by_role("button", name="Log out").click()
    field(page, "Password").wait_for()
    assert field(page, "Password").get_attribute("type") == "password"
    assert violations == [], violations

    # markup inserted as HTML (React's dangerouslySetInnerHTML does exactly this) with a
    # handler of its own, or a javascript: link that gets clicked: neither runs, both are
    # reported (a <script> in such markup never runs anyway)
    for kind in ("handler", "link"):
        seen = page.evaluate(INSERT, [kind, INJECTED])
        assert seen == {"violation": True, "ran": None}, (kind, seen)


#: Inserts ``html`` (kind ``handler``) or a ``javascript:`` link and clicks it (``link``);
#: answers whether a violation was reported (within 10 s) and whether the inserted code ran.
INSERT = """([kind, html]) => new Promise((done) => {
    let violation = false;
    document.addEventListener("securitypolicyviolation", () => { violation = true; }, true);
    if (kind === "handler") {
        const div = document.createElement("div");
        div.innerHTML = html;
        document.body.appendChild(div);
    } else {
        const div = document.createElement("div");
        div.innerHTML = '<a id="injected-link" href="javascript:window.__injected = 2">x</a>';
        document.body.appendChild(div);
        document.getElementById("injected-link").click();
    }
    const t0 = Date.now();
    const poll = () => {
        if (violation || Date.now() - t0 > 10000) {
            done({violation: violation, ran: window.__injected === undefined ? null : window.__injected});
        } else { setTimeout(poll, 50); }
    };
    poll();
})"""  # noqa: E501


def test_other_host_names_and_cross_site_websockets_are_refused(
    app: DashboardApp,  # noqa: F811
) -> None:
    s = app.settings
    for port in (s.dashboard_port, s.patient_screen_port):
        base = f"http://127.0.0.1:{port}/"
        ok = httpx.get(base)
        assert ok.status_code == 200 and "content-security-policy" in ok.headers
        # a page of attacker.example whose name now resolves to 127.0.0.1 (DNS rebinding)
        rebound = httpx.get(base, headers={"Host": f"attacker.example:{port}"})
        assert rebound.status_code == 403, rebound.text
        assert "attacker.example" in rebound.text
        assert rebound.headers["content-security-policy"] == content_security_policy()

        def ws(origin: str | None, port: int = port) -> None:
            extra = {} if origin is None else {"Origin": origin}
            with connect(f"ws://127.0.0.1:{port}/", subprotocols=[Subprotocol("viser-v1")],
                         additional_headers=extra, open_timeout=10):  # fmt: skip
                pass

        ws(f"http://127.0.0.1:{port}")  # the dashboard's own page: accepted
        ws(None)  # a non-browser client sends no Origin
        with pytest.raises(websockets.InvalidStatus) as refused:
            ws("http://attacker.example")
        assert refused.value.response.status_code == 403
