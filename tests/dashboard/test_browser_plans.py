"""A treatment plan in the dashboard, in headless Chromium: the clinician prescribes a plan
on the Patients tab, the Session tab offers today's prescribed session, the session run
from it is stored under the plan and counted in the week, and the clinician's notes on it
are kept with it."""

from __future__ import annotations

from pathlib import Path

import pytest
from playwright.sync_api import expect
from sqlalchemy import select

from myoreach.storage import TrainingSession, TreatmentPlan
from myoreach_dashboard.app import DashboardApp
from myoreach_dashboard.records import PatientInput

from .conftest import CLINICIAN_ID, CONSENT
from .test_browser import (  # the browser fixtures and helpers of the main browser tests
    app,  # noqa: F401
    choose,
    field,
    fill_synced,
    new_page,  # noqa: F401
    newest_tab,
    open_patient,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_a_prescribed_plan_gives_todays_session_and_counts_it(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    app.records.create_patient(
        PatientInput(code="P-PLAN"), consent=CONSENT, creator_id=CLINICIAN_ID
    )
    page = new_page()
    open_patient(page, app.url, "P-PLAN")
    page.get_by_text("Treatment plan", exact=True).click()
    page.get_by_text("No treatment plan covers today.").first.wait_for()
    plan = newest_tab(app).patients.plan
    fill_synced(field(page, "Passes a session"), "1", lambda: str(int(plan.passes.value)))
    fill_synced(field(page, "Goal"), "Reach the far side", lambda: plan.goal.value)
    page.get_by_role("button", name="Prescribe plan").click()
    page.get_by_text("Prescribed for P-PLAN").wait_for()
    page.get_by_text("session 1 of 3 this week").first.wait_for()
    page.screenshot(path=artifacts_dir / "plan_01_prescribed.png")
    with app.session_factory() as db:
        stored = db.scalars(select(TreatmentPlan)).one()
        assert (stored.paths, stored.passes_per_session, stored.goal) == (
            ["circle"],
            1,
            "Reach the far side",
        )
        assert (stored.end_date - stored.start_date).days == 27

    # the Session tab offers the plan's session: the controls follow it at one click
    page.get_by_role("tab", name="Session").click()
    page.get_by_text("Today's plan: Circle").wait_for()
    choose(page, "Path", "co-ptp")
    expect(field(page, "Path")).to_have_value("co-ptp", timeout=30_000)
    page.get_by_role("button", name="Use today's plan").click()
    expect(field(page, "Path")).to_have_value("circle", timeout=30_000)
    expect(field(page, "Passes")).to_have_value("1", timeout=30_000)
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("Session: running").wait_for()
    page.get_by_text("Pass metrics").wait_for(timeout=120_000)
    # the pass took place: the week's next session is the second
    page.locator("text=session 2 of 3 this week >> visible=true").first.wait_for(timeout=60_000)
    # notes on the session just run, kept with it
    session = newest_tab(app).session
    notes = page.locator("xpath=//label[normalize-space()='Session notes']/following::textarea[1]")
    fill_synced(notes, "Tired after the pass.", lambda: session.session_notes.value)
    page.get_by_role("button", name="Save session notes").click()
    page.get_by_text("Saved the notes of session").wait_for()
    page.screenshot(path=artifacts_dir / "plan_02_session_counted.png")
    with app.session_factory() as db:
        (s,) = db.scalars(select(TrainingSession)).all()
        assert s.plan_id == stored.id and s.status == "completed"
        assert s.notes == "Tired after the pass."


def second_field(page, label: str):  # type: ignore[no-untyped-def]
    """The input after the second GUI label ``label`` (the Edit folder repeats the New
    patient form's labels)."""
    xpath = f"xpath=(//label[normalize-space()='{label}'])[2]/following::input[1]"
    return page.locator(xpath).first


def test_a_patients_details_are_edited_whole_or_not_at_all_and_it_is_archived(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    from myoreach.storage import Patient

    created = app.records.create_patient(
        PatientInput(code="P-EDIT", age=60, diagnosis="stroke"),
        consent=CONSENT,
        creator_id=CLINICIAN_ID,
    )
    page = new_page()
    open_patient(page, app.url, "P-EDIT")
    page.get_by_text("Edit patient", exact=True).click()
    page.get_by_text("the code never changes").wait_for()
    edit = newest_tab(app).patients.edit
    expect(second_field(page, "Age [years]")).to_have_value("60", timeout=30_000)
    # a bad age: refused with the reason, nothing changed
    fill_synced(second_field(page, "Diagnosis"), "ischaemic stroke", lambda: edit.diagnosis.value)
    fill_synced(second_field(page, "Age [years]"), "sixty", lambda: edit.age.value)
    page.get_by_role("button", name="Save patient details").click()
    page.get_by_text("Not saved: age must be a number").wait_for()
    with app.session_factory() as db:
        p = db.get(Patient, created.id)
        assert p is not None and (p.age, p.diagnosis) == (60, "stroke")
    fill_synced(second_field(page, "Age [years]"), "61", lambda: edit.age.value)
    fill_synced(second_field(page, "Height [cm]"), "172.5", lambda: edit.height.value)
    page.get_by_role("button", name="Save patient details").click()
    page.get_by_text("Saved the details of P-EDIT").wait_for()
    page.get_by_text("ischaemic stroke").first.wait_for()  # the page shows the stored value
    page.screenshot(path=artifacts_dir / "patient_edit.png")
    with app.session_factory() as db:
        p = db.get(Patient, created.id)
        assert p is not None
        assert (p.code, p.age, p.diagnosis, p.height_cm) == ("P-EDIT", 61, "ischaemic stroke",
                                                             172.5)  # fmt: skip

    # archived after a confirmation: it leaves the list, keeps its record, and comes back
    page.get_by_role("button", name="Archive patient").click()
    page.get_by_role("button", name="Archive", exact=True).click()
    page.get_by_text("Archived P-EDIT").wait_for()
    with app.session_factory() as db:
        p = db.get(Patient, created.id)
        assert p is not None and p.archived_at is not None and p.archived_by == "dr_ada"
    expect(page.get_by_role("cell", name="P-EDIT", exact=True)).to_have_count(0, timeout=30_000)
    page.get_by_role("button", name="Restore patient").click()
    page.get_by_text("Restored P-EDIT").wait_for()
    page.get_by_role("cell", name="P-EDIT", exact=True).wait_for()
    with app.session_factory() as db:
        p = db.get(Patient, created.id)
        assert p is not None and p.archived_at is None


def test_without_a_consent_the_session_is_refused_until_one_is_recorded(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    from myoreach.storage import Consent

    app.records.create_patient(PatientInput(code="P-NOCONS"), creator_id=CLINICIAN_ID)
    page = new_page()
    open_patient(page, app.url, "P-NOCONS")
    page.get_by_role("tab", name="Session").click()
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("has no treatment consent on record").first.wait_for()
    with app.session_factory() as db:
        assert db.scalars(select(TrainingSession)).all() == []  # nothing was written
    page.get_by_role("tab", name="Patients").click()
    page.get_by_text("Consent", exact=True).click()
    page.get_by_text("no treatment consent on record; sessions are refused").wait_for()
    consent = newest_tab(app).patients.consent
    fill_synced(field(page, "Consent given on"), "2026-12-01", lambda: consent.given_on.value)
    fill_synced(field(page, "Consent note"), "form in file 12", lambda: consent.note.value)
    page.get_by_role("button", name="Record consent").click()
    page.get_by_text("treatment consent in force since 2026-12-01").wait_for()
    page.screenshot(path=artifacts_dir / "consent_recorded.png")
    with app.session_factory() as db:
        (c,) = db.scalars(select(Consent)).all()
        assert (c.given_on.isoformat(), c.scopes, c.note, c.recorded_by) == (
            "2026-12-01",
            ["treatment"],
            "form in file 12",
            "dr_ada",
        )
    page.get_by_role("button", name="Withdraw consent").click()
    page.get_by_text("Withdrew consent").wait_for()
    page.get_by_text("no treatment consent on record; sessions are refused").wait_for()
    with app.session_factory() as db:
        (c,) = db.scalars(select(Consent)).all()
        assert c.withdrawn_on is not None and c.withdrawn_by == "dr_ada"


def test_a_plans_assistance_is_prescribed_and_set_by_todays_plan(
    app: DashboardApp,  # noqa: F811
    new_page,  # noqa: F811
    artifacts_dir: Path,
) -> None:
    """The plan form's assistance is stored with the plan and read back in words; "Use
    today's plan" sets the Session tab's assistance to it. The in-process station runs only
    the published session, so it refuses the start and writes nothing (the live station
    runs it: tests/dashboard/test_relay_mode.py)."""
    app.records.create_patient(
        PatientInput(code="P-AAN"), consent=CONSENT, creator_id=CLINICIAN_ID
    )
    page = new_page()
    open_patient(page, app.url, "P-AAN")
    page.get_by_text("Treatment plan", exact=True).click()
    page.get_by_text("No treatment plan covers today.").first.wait_for()
    page.get_by_text("Plan assistance: guidance and speed", exact=True).click()
    plan = newest_tab(app).patients.plan
    choose(page, "Plan assistance", "Adapts to the patient")
    expect(page.get_by_text("Plan guidance range [%]", exact=True)).to_be_visible(timeout=30_000)
    page.get_by_role("button", name="Prescribe plan").click()
    page.get_by_text("Prescribed for P-AAN").wait_for()
    page.get_by_text("assistance: adapts to the patient").first.wait_for()
    assert plan.assistance.kind.value == "Adapts to the patient"
    with app.session_factory() as db:
        stored = db.scalars(select(TreatmentPlan)).one()
        assert stored.assistance is not None and stored.assistance["adaptive"]

    page.get_by_role("tab", name="Session").click()
    page.get_by_text("Today's plan: Circle").wait_for()
    session = newest_tab(app).session
    assert session.assistance.kind.value == "Fixed"
    page.get_by_role("button", name="Use today's plan").click()
    page.get_by_text("Assistance: guidance and speed", exact=True).click()
    expect(field(page, "Assistance")).to_have_value("Adapts to the patient", timeout=30_000)
    expect(page.get_by_text("Guidance range [%]", exact=True)).to_be_visible(timeout=30_000)
    page.get_by_role("button", name="Start session").click()
    page.get_by_text("run on the live station").wait_for()
    page.screenshot(path=artifacts_dir / "plan_03_assistance.png")
    with app.session_factory() as db:
        assert db.scalars(select(TrainingSession)).all() == []
