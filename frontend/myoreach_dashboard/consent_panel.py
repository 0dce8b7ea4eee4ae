"""Consent folder of the Patients tab: the open patient's recorded consents, recording a new
one and withdrawing one (rules: :mod:`myoreach.services.consents`; a treatment consent in
force is needed before any session)."""

from __future__ import annotations

from collections.abc import Callable
from datetime import date

import viser

from myoreach.services.consents import ConsentFields
from myoreach.storage.people import CONSENT_SCOPES
from myoreach_dashboard.form_fields import act, parse_day
from myoreach_dashboard.records import ConsentRow, PatientRecords, RecordError, Viewer

#: What each scope means, in the clinic's words.
SCOPE_NAMES: dict[str, str] = {
    "treatment": "treatment with the robot",
    "data_export": "session data leaving the station (exports)",
    "research": "use in research",
}
NONE = "(none)"


def consents_markdown(code: str, rows: list[ConsentRow], today: date) -> str:
    """The patient's consents in words, the one in force for treatment first in mind."""
    in_force = [
        r for r in rows
        if "treatment" in r.scopes and r.given_on <= today
        and (r.withdrawn_on is None or r.withdrawn_on > today)
    ]  # fmt: skip
    head = (
        f"Patient **{code}**: treatment consent **in force** since {in_force[0].given_on}."
        if in_force
        else f"Patient **{code}**: **no treatment consent on record**; sessions are refused "
        "until one is recorded."
    )
    if not rows:
        return head
    lines = ["| Given | Covers | Recorded by | Withdrawn |", "|---|---|---|---|"]
    lines += [
        f"| {r.given_on} | {', '.join(SCOPE_NAMES.get(s, s) for s in r.scopes)} "
        f"| {r.recorded_by or '–'} | {r.withdrawn_on or '–'} |"
        for r in rows
    ]
    return head + "\n\n" + "\n".join(lines)


class ConsentPanel:
    """Builds the consent widgets in ``client``'s GUI (call inside the Patients tab).

    Args:
        client: the logged-in browser tab.
        records: the patient store.
        touch: called on every interaction (resets the idle timer).
        viewer: the logged-in account (care-team rule; reads and changes audited as it).
        today: the day consents are judged on.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        records: PatientRecords,
        touch: Callable[[], None],
        viewer: Viewer,
        today: Callable[[], date],
    ) -> None:
        self.records = records
        self.viewer = viewer
        self._touch = touch
        self._today = today
        self._patient: tuple[int, str] | None = None
        self._open_ids: dict[str, int] = {}
        gui = client.gui
        with gui.add_folder("Consent", expand_by_default=False):
            self.summary = gui.add_markdown("_Open a patient to see its consents._")
            self.given_on = gui.add_text("Consent given on", "", hint="YYYY-MM-DD (empty: today)")
            self.scopes = {
                s: gui.add_checkbox(f"Covers {SCOPE_NAMES[s]}", initial_value=s == "treatment")
                for s in CONSENT_SCOPES
            }
            self.note = gui.add_text("Consent note", "", hint="Where the signed form is kept")
            self.record_button = gui.add_button("Record consent", disabled=True)
            self.withdraw_choice = gui.add_dropdown("Consent to withdraw", options=(NONE,))
            self.withdraw_button = gui.add_button("Withdraw consent", disabled=True)
            self.message = gui.add_markdown("")
        self.record_button.on_click(lambda _: self._interact(self._record))
        self.withdraw_button.on_click(lambda _: self._interact(self._withdraw))

    def _interact(self, action: Callable[[], None]) -> None:
        act(self._touch, self.message, action)

    def show(self, patient_id: int, code: str) -> None:
        """Show the consents of ``patient_id`` (code ``code``)."""
        self._patient = (patient_id, code)
        rows = self.records.consents(patient_id, self.viewer)
        self.summary.content = consents_markdown(code, rows, self._today())
        self._open_ids = {
            f"{r.given_on}: {', '.join(r.scopes)} (#{r.id})": r.id
            for r in rows
            if r.withdrawn_on is None
        }
        self.withdraw_choice.options = tuple(self._open_ids) or (NONE,)
        self.record_button.disabled = False
        self.withdraw_button.disabled = not self._open_ids

    def _record(self) -> None:
        if self._patient is None:
            raise RecordError("open a patient first")
        pid, code = self._patient
        day = parse_day(self.given_on.value, "the day") or self._today()
        scopes = tuple(s for s, box in self.scopes.items() if box.value)
        self.records.record_consent(
            pid, ConsentFields(day, scopes, self.note.value), self.viewer.username, self.viewer
        )
        self.show(pid, code)
        self.message.content = f"Recorded the consent of **{code}** given on {day}."

    def _withdraw(self) -> None:
        consent_id = self._open_ids.get(self.withdraw_choice.value)
        if self._patient is None or consent_id is None:
            raise RecordError("choose a consent to withdraw")
        pid, code = self._patient
        self.records.withdraw_consent(pid, consent_id, self.viewer.username, self.viewer)
        self.show(pid, code)
        self.message.content = f"Withdrew consent #{consent_id} of **{code}** from today."
