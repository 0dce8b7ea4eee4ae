"""Patients tab of the clinician dashboard: list, search, create, open one; its notes and
scores, treatment plan, progress and exports."""

from __future__ import annotations

from collections.abc import Callable
from datetime import date

import viser

from myoreach.services.consents import ConsentFields
from myoreach.services.patients import INSTRUMENT_RANGES
from myoreach.services.plans import utc_today
from myoreach.services.progress import ProgressOut
from myoreach.storage.people import SEXES, SIDES
from myoreach_dashboard.consent_panel import ConsentPanel, parse_day
from myoreach_dashboard.formatting import patient_page, patients_table
from myoreach_dashboard.patient_edit import PatientEditPanel, optional_number
from myoreach_dashboard.plan_panel import PlanPanel
from myoreach_dashboard.progress_chart import progress_figure
from myoreach_dashboard.records import (
    EXPORT_FORMATS,
    PatientInput,
    PatientRecords,
    RecordError,
    Viewer,
)

NO_PATIENT = "(none)"
#: The instruments offered for a clinical score.
SCORE_INSTRUMENTS: tuple[str, ...] = tuple(INSTRUMENT_RANGES)


def _empty_progress() -> ProgressOut:
    return ProgressOut(patient_id=0, series=[])


class PatientsPanel:
    """Builds the patients widgets in ``client``'s GUI (call inside a tab context).

    Args:
        client: the logged-in browser tab.
        records: the patient store.
        on_open: called with the patient's id and code when the clinician opens a patient.
        touch: called on every interaction (resets the idle timer).
        viewer: the logged-in account: only its care teams' patients are listed, opened and
            exported (an admin's: all), and each read is audited.
        on_plan_change: called after a treatment plan was prescribed or ended.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        records: PatientRecords,
        on_open: Callable[[int, str], None],
        touch: Callable[[], None],
        viewer: Viewer,
        on_plan_change: Callable[[], None] = lambda: None,
    ) -> None:
        self.client = client
        self.viewer = viewer
        self.actor = viewer.username
        self.records = records
        self._on_open = on_open
        self._touch = touch
        self._ids: dict[str, int] = {}
        gui = client.gui
        self.search = gui.add_text("Search", "", hint="Part of a patient code or diagnosis")
        self.show_archived = gui.add_checkbox("Show archived patients", initial_value=False)
        self.table = gui.add_markdown("")
        self.choice = gui.add_dropdown("Patient", options=(NO_PATIENT,))
        self.open_button = gui.add_button("Open patient")
        with gui.add_folder("New patient"):
            self.code = gui.add_text("Code", "", hint="Pseudonymous code, no names")
            self.age = gui.add_text("Age [years]", "")
            self.sex = gui.add_dropdown("Sex", options=SEXES, initial_value="unknown")
            self.height = gui.add_text("Height [cm]", "")
            self.weight = gui.add_text("Weight [kg]", "")
            self.side = gui.add_dropdown("Affected side", options=SIDES, initial_value="none")
            self.diagnosis = gui.add_text("Diagnosis", "")
            self.consent_on = gui.add_text(
                "Treatment consent given on", "",
                hint="YYYY-MM-DD, as on the signed form (empty: none yet; sessions need one)",
            )  # fmt: skip
            self.consent_export = gui.add_checkbox(
                "Consent covers exporting their data", initial_value=False,
                hint="Tick when the signed form also agrees to the export of the patient's "
                "session data (CSV, JSON, EDF+); without it exports are refused",
            )  # fmt: skip
            self.create_button = gui.add_button("Create patient")
        self.message = gui.add_markdown("")
        self.detail = gui.add_markdown("_Open a patient to see demographics and sessions._")
        self.edit = PatientEditPanel(client, records, touch, viewer, self._saved)
        with gui.add_folder("Notes and clinical scores", expand_by_default=False):
            self.notes = gui.add_text(
                "Patient notes", "", multiline=True, hint="Free text about the patient"
            )
            self.save_notes_button = gui.add_button("Save notes")
            self.score_instrument = gui.add_dropdown(
                "Instrument", options=SCORE_INSTRUMENTS, initial_value=SCORE_INSTRUMENTS[0]
            )
            self.score_value = gui.add_text("Score", "", hint="The instrument's total score")
            self.score_date = gui.add_text("Assessed on", "", hint="YYYY-MM-DD (empty: today)")
            self.add_score_button = gui.add_button("Add score")
        self.save_notes_button.on_click(lambda _: self._interact(self._save_notes))
        self.add_score_button.on_click(lambda _: self._interact(self._add_score))
        self.consent = ConsentPanel(client, records, touch, viewer, today=utc_today)
        self.plan = PlanPanel(client, records, touch, viewer, on_change=on_plan_change)
        with gui.add_folder("Progress and export", expand_by_default=False):
            self.progress = gui.add_plotly(progress_figure(_empty_progress()), aspect=1.8)
            self.export_session = gui.add_dropdown("Session", options=(NO_PATIENT,))
            self.export_format = gui.add_dropdown("Format", options=EXPORT_FORMATS)
            self.export_button = gui.add_button("Download session")
            self.session_report_button = gui.add_button(
                "Print session report", hint="A PDF of the chosen session, to print or file"
            )
            self.patient_report_button = gui.add_button(
                "Print patient report", hint="A PDF of all the patient's sessions, progress, "
                "scores and notes"
            )  # fmt: skip
        self._open_id: int | None = None
        self._open_code = ""
        self._sessions: dict[str, int] = {}
        self.export_button.on_click(lambda _: self._interact(self._export))
        self.session_report_button.on_click(lambda _: self._interact(self._session_report))
        self.patient_report_button.on_click(lambda _: self._interact(self._patient_report))

        self.search.on_update(lambda _: self._interact(self.refresh))
        self.show_archived.on_update(lambda _: self._interact(self.refresh))
        self.open_button.on_click(lambda _: self._interact(self._open))
        self.create_button.on_click(lambda _: self._interact(self._create))
        self.refresh()

    def _interact(self, action: Callable[[], None]) -> None:
        self._touch()
        action()

    def refresh(self) -> None:
        """Re-read the list with the current search text."""
        patients = self.records.list_patients(
            self.search.value, self.viewer, include_archived=self.show_archived.value
        )
        self.table.content = patients_table(patients)
        self._ids = {p.code: p.id for p in patients}
        options = tuple(self._ids) or (NO_PATIENT,)
        current = self.choice.value
        self.choice.options = options
        if current in options:
            self.choice.value = current  # type: ignore[misc]  # viser's setter follows another def

    def _open(self) -> None:
        pid = self._ids.get(self.choice.value)
        if pid is None:
            self.message.content = "**Choose a patient first.**"
            return
        self._on_open(pid, self.show(pid))

    def show(self, patient_id: int) -> str:
        """Show the page, progress chart and exportable sessions of ``patient_id``; returns
        the patient's code."""
        self._open_id = patient_id
        detail = self.records.detail(patient_id, self.viewer)
        self.detail.content = patient_page(detail)
        self.progress.figure = progress_figure(
            self.records.progress(patient_id, self.viewer), detail.scores
        )
        self._sessions = {label: sid for sid, label in self.records.session_choices(patient_id)}
        self.export_session.options = tuple(self._sessions) or (NO_PATIENT,)
        self._open_code = detail.patient.code
        self.notes.value = detail.notes  # type: ignore[misc]  # viser's setter follows another def
        self.consent.show(patient_id, detail.patient.code)
        self.plan.show(patient_id, detail.patient.code)
        self.edit.show(detail)
        return detail.patient.code

    def _saved(self, patient_id: int) -> None:
        """A patient's details changed: the list and the page show the stored ones."""
        self.refresh()
        self.show(patient_id)

    def _save_notes(self) -> None:
        if self._open_id is None:
            self.message.content = "**Open a patient first.**"
            return
        try:
            self.records.set_notes(self._open_id, self.notes.value, self.actor, self.viewer)
        except RecordError as e:
            self.message.content = f"**Notes not saved:** {e}"
            return
        self.message.content = f"Saved the notes of **{self._open_code}**."

    def _add_score(self) -> None:
        if self._open_id is None:
            self.message.content = "**Open a patient first.**"
            return
        try:
            value = optional_number(self.score_value.value, "score", float)
            if value is None:
                raise RecordError("enter the score")
            on = parse_day(self.score_date.value, "the date") or date.today()
            instrument = self.score_instrument.value
            self.records.add_score(self._open_id, instrument, value, on, self.actor, self.viewer)
        except RecordError as e:
            self.message.content = f"**Score not added:** {e}"
            return
        self.score_value.value = ""  # type: ignore[misc]  # viser's setter follows another def
        self.show(self._open_id)
        self.message.content = f"Added {instrument} {value:g} ({on}) for **{self._open_code}**."

    def _chosen_session(self) -> int | None:
        sid = None if self._open_id is None else self._sessions.get(self.export_session.value)
        if sid is None:
            self.message.content = "**Open a patient with a session first.**"
        return sid

    def _session_report(self) -> None:
        sid = self._chosen_session()
        if sid is not None and self._open_id is not None:
            self._send_report(self._open_id, sid, f"myoreach_session_{sid}_report.pdf")

    def _patient_report(self) -> None:
        if self._open_id is None:
            self.message.content = "**Open a patient first.**"
            return
        self._send_report(self._open_id, None, f"myoreach_patient_{self._open_code}_report.pdf")

    def _send_report(self, patient_id: int, session_id: int | None, name: str) -> None:
        try:
            pdf = self.records.report_pdf(patient_id, session_id, self.actor, self.viewer)
        except RecordError as e:
            self.message.content = f"**No report:** {e}"
            return
        self.client.send_file_download(name, pdf, save_immediately=True)
        self.message.content = f"Report {name} ready ({len(pdf) // 1024} kB): open it to print."

    def _export(self) -> None:
        sid = self._chosen_session()
        if sid is None:
            return
        fmt = self.export_format.value
        try:
            data = self.records.export_session(sid, fmt, self.actor, self.viewer)
        except RecordError as e:
            self.message.content = f"**Export failed:** {e}"
            return
        self.client.send_file_download(f"myoreach_session_{sid}.{fmt}", data, save_immediately=True)
        self.message.content = f"Exported session {sid} ({fmt}, {len(data)} bytes)."

    def _create(self) -> None:
        try:
            age = optional_number(self.age.value, "age", int)
            new = PatientInput(
                code=self.code.value,
                age=None if age is None else int(age),
                sex=self.sex.value,
                height_cm=optional_number(self.height.value, "height", float),
                weight_kg=optional_number(self.weight.value, "weight", float),
                affected_side=self.side.value,
                diagnosis=self.diagnosis.value,
            )
            given = parse_day(self.consent_on.value, "the consent's day")
            scopes = ("treatment", "data_export") if self.consent_export.value else ("treatment",)
            consent = None if given is None else ConsentFields(
                given, scopes, "recorded at registration"
            )  # fmt: skip
            created = self.records.create_patient(new, self.actor, self.viewer.user_id, consent)
        except RecordError as e:
            self.message.content = f"**Not created:** {e}"
            return
        self.message.content = f"Created patient **{created.code}**."
        for field in (self.code, self.age, self.height, self.weight, self.diagnosis,
                      self.consent_on):  # fmt: skip
            field.value = ""  # type: ignore[misc]  # viser's setter follows another def
        # the next patient starts from the defaults, not from this one's sex and side
        self.consent_export.value = False  # type: ignore[misc]  # viser's setter
        self.sex.value = "unknown"  # type: ignore[misc]  # viser's setter follows another def
        self.side.value = "none"  # type: ignore[misc]  # viser's setter follows another def
        self.search.value = ""  # type: ignore[misc]  # viser's setter follows another def
        self.refresh()
        self.choice.value = created.code  # type: ignore[misc]  # viser's setter follows another def
        self._open()
