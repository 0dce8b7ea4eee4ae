"""Accounts in the dashboard, in headless Chromium: an admin creates and deactivates an
account, and a tab of that account loses its log-in at once; clinicians see no Accounts tab;
the audit log is paged and filtered."""

from __future__ import annotations

from pathlib import Path

import pytest

from myoreach.services.accounts import create_account
from myoreach.services.passwords import Passwords
from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.records import PatientInput

from .conftest import CLINICIAN, CONSENT
from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    choose,
    field,
    fill_synced,
    new_page,  # noqa: F401
    newest_tab,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

ADMIN = ("head_nurse", "admin-password-1")


# In the page: "done" once the password-changed notice shows, "empty" once the repeat field
# is empty (the server refused the click and cleared the fields), else false (still waiting).
ANSWERED_JS = """(label) => {
  if (document.body.innerText.includes("Password changed: log in with the new one.")) return "done";
  const xp = `//label[normalize-space()='${label}']/following::input[1]`;
  const input = document.evaluate(xp, document, null, XPathResult.FIRST_ORDERED_NODE_TYPE, null)
    .singleNodeValue;
  return input !== null && input.value === "" ? "empty" : false;
}"""


def log_in_as(page, url: str, username: str, password: str) -> None:
    page.goto(url)
    field(page, "Username").fill(username)
    field(page, "Password").fill(password)
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("button", name="Log out").wait_for()


def test_an_admin_manages_accounts_and_a_deactivated_tab_is_logged_out(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    with app.session_factory() as db:
        create_account(db, Passwords(1, 1024, 1), *ADMIN[:1], "admin", ADMIN[1], "test")
    app.records.create_patient(
        PatientInput(code="P-TEAM"), consent=CONSENT
    )  # on nobody's care team yet

    clinician = new_page()
    log_in_as(clinician, app.url, *CLINICIAN)
    assert clinician.get_by_role("tab", name="Patients").is_visible()
    assert clinician.get_by_role("tab", name="Accounts").count() == 0  # not for clinicians
    clinician.close()  # two pages at a time: each renders its 3D view in software

    admin = new_page()
    log_in_as(admin, app.url, *ADMIN)
    admin.get_by_role("tab", name="Accounts").click()
    admin.get_by_text(CLINICIAN[0]).first.wait_for()  # the accounts table
    # a new account; both password fields are masked
    assert field(admin, "First password").get_attribute("type") == "password"
    assert field(admin, "New password").get_attribute("type") == "password"
    field(admin, "User name").fill("dr_new")
    field(admin, "First password").fill("short")
    admin.get_by_role("button", name="Create account").click()
    admin.get_by_text("Not changed: password must have at least 10").wait_for()
    field(admin, "User name").fill("dr_new")
    field(admin, "First password").fill("a-good-first-password")
    admin.get_by_role("button", name="Create account").click()
    admin.get_by_text("Created clinician dr_new.").wait_for()
    assert field(admin, "First password").input_value() == ""  # not left on the screen

    # the admin puts it on P-TEAM's care team; it logs in elsewhere and sees that patient
    choose(admin, "Account", "dr_new")
    choose(admin, "Patient of the team", "P-TEAM")
    admin.get_by_role("button", name="Add account to the care team").click()
    admin.get_by_text("dr_new is on the care team of P-TEAM.").wait_for()
    admin.get_by_text("Care team of P-TEAM: dr_new").wait_for()
    other = new_page()
    log_in_as(other, app.url, "dr_new", "a-good-first-password")
    choose(other, "Patient", "P-TEAM")
    # the admin deactivates it: that tab is logged out
    choose(admin, "Account", "dr_new")
    admin.get_by_role("button", name="Deactivate").click()
    admin.get_by_text("dr_new is deactivated and logged out everywhere.").wait_for()
    other.get_by_text("Your account was changed or logged out").wait_for()
    assert other.get_by_role("button", name="Log in").is_visible()
    field(other, "Username").fill("dr_new")
    field(other, "Password").fill("a-good-first-password")
    other.get_by_role("button", name="Log in").click()
    other.get_by_text("Invalid username or password.").wait_for()

    # the last active admin cannot deactivate itself
    choose(admin, "Account", ADMIN[0])
    admin.get_by_role("button", name="Deactivate").click()
    admin.get_by_text("Not changed: this is the last active admin").wait_for()

    # the audit log, filtered by action
    admin.get_by_text("Audit log").click()
    field(admin, "Action").fill("account_update")
    field(admin, "Action").press("Enter")
    admin.get_by_text("Entries 1–1 of 1").wait_for()
    assert admin.get_by_role("cell", name="account_update").count() == 1
    admin.screenshot(path=artifacts_dir / "30_accounts.png", full_page=True)


def test_a_clinician_changes_their_own_password_in_the_dashboard(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
) -> None:
    page = new_page()
    log_in_as(page, app.url, *CLINICIAN)
    page.get_by_text("My password", exact=True).click()
    labels = ("Current password", "New password (10+ characters)", "Repeat the new password")
    for label in labels:
        field(page, label).wait_for()
        assert field(page, label).get_attribute("type") == "password"  # masked
    new = "my-own-new-password"
    # each field reaches the server before the next is filled (fill_synced: viser's client
    # throttle would drop a field's update overtaken by the next one)
    held = newest_tab(app).own_password

    def fill_all(values: tuple[str, str, str]) -> None:
        for label, value, handle in zip(labels, values, held, strict=True):
            fill_synced(field(page, label), value, lambda h=handle: h.value)

    fill_all(("not-my-password", new, new))
    page.get_by_role("button", name="Change my password").click()
    page.get_by_text("The current password is wrong.").wait_for()
    # the refusal empties the fields on the server; then the right password
    page.wait_for_function(ANSWERED_JS, arg=labels[2], timeout=60_000)
    fill_all((CLINICIAN[1], new, new))
    page.get_by_role("button", name="Change my password").click()
    # logged out, told why; the old password no longer opens the dashboard, the new one does
    page.get_by_text("Password changed: log in with the new one.").wait_for()
    field(page, "Password").fill(CLINICIAN[1])
    field(page, "Username").fill(CLINICIAN[0])
    page.get_by_role("button", name="Log in").click()
    page.get_by_text("Invalid username or password.").wait_for()
    log_in_as(page, app.url, CLINICIAN[0], new)
