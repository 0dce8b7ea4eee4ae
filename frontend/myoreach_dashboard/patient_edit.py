"""Edit folder of the Patients tab: change the open patient's demographics (the code never
changes), archive or restore the patient (rules: :mod:`myoreach.services.patients`)."""

from __future__ import annotations

from collections.abc import Callable

import viser

from myoreach.storage.people import SEXES, SIDES
from myoreach_dashboard.form_fields import optional_number
from myoreach_dashboard.records import PatientDetail, PatientRecords, RecordError, Viewer


def _shown(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


class PatientEditPanel:
    """Builds the edit widgets in ``client``'s GUI (call inside the Patients tab).

    Args:
        client: the logged-in browser tab.
        records: the patient store.
        touch: called on every interaction (resets the idle timer).
        viewer: the logged-in account (care-team rule; the change is audited as it).
        on_saved: called with the patient's id after a change was stored (the page
            re-reads it).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        records: PatientRecords,
        touch: Callable[[], None],
        viewer: Viewer,
        on_saved: Callable[[int], None],
    ) -> None:
        self.records = records
        self.viewer = viewer
        self._touch = touch
        self._on_saved = on_saved
        self._patient: tuple[int, str] | None = None
        gui = client.gui
        with gui.add_folder("Edit patient", expand_by_default=False):
            self.title = gui.add_markdown("_Open a patient to change its details._")
            self.age = gui.add_text("Age [years]", "", hint="Empty: unknown")
            self.sex = gui.add_dropdown("Sex", options=SEXES, initial_value="unknown")
            self.height = gui.add_text("Height [cm]", "", hint="Empty: unknown")
            self.weight = gui.add_text("Weight [kg]", "", hint="Empty: unknown")
            self.side = gui.add_dropdown("Affected side", options=SIDES, initial_value="none")
            self.diagnosis = gui.add_text("Diagnosis", "")
            self.save_button = gui.add_button("Save patient details", disabled=True)
            self.archive_button = gui.add_button(
                "Archive patient", disabled=True, color="gray",
                hint="Treatment over: every record stays; the patient leaves the list and gets "
                "no new session or plan until restored.",
            )  # fmt: skip
            self.message = gui.add_markdown("")
        self._client = client
        self._archived = False
        self.save_button.on_click(lambda _: self._save())
        self.archive_button.on_click(lambda _: self._archive_or_restore())

    def show(self, detail: PatientDetail) -> None:
        """Fill the fields with the open patient's stored details."""
        p = detail.patient
        self._patient = (p.id, p.code)
        self.title.content = f"Patient **{p.code}** (the code never changes)"
        self.age.value = "" if p.age is None else str(p.age)  # type: ignore[misc]
        self.sex.value = p.sex  # type: ignore[misc]  # viser's setter follows another def
        self.height.value = _shown(detail.height_cm)  # type: ignore[misc]
        self.weight.value = _shown(detail.weight_kg)  # type: ignore[misc]
        self.side.value = p.affected_side  # type: ignore[misc]
        self.diagnosis.value = p.diagnosis  # type: ignore[misc]
        self.save_button.disabled = False
        self._archived = p.archived
        self.archive_button.label = "Restore patient" if p.archived else "Archive patient"
        self.archive_button.disabled = False
        if p.archived:
            self.title.content += "  \n**Archived**: restore the patient to treat again."
        self.message.content = ""

    def _archive_or_restore(self) -> None:
        self._touch()
        if self._patient is None:
            self.message.content = "**Open a patient first.**"
            return
        if self._archived:
            self._set_archived(False)
            return
        _, code = self._patient
        with self._client.gui.add_modal(f"Archive patient {code}?") as modal:
            self._client.gui.add_markdown(
                "Every record stays (sessions, scores, plans, exports). The patient leaves the "
                "list (tick *Show archived patients* to find it) and gets no new session or "
                "plan until restored."
            )
            go = self._client.gui.add_button("Archive", color="orange")
            cancel = self._client.gui.add_button("Cancel")

        def archive(_: object) -> None:
            modal.close()
            self._set_archived(True)

        go.on_click(archive)
        cancel.on_click(lambda _: modal.close())

    def _set_archived(self, archived: bool) -> None:
        assert self._patient is not None
        pid, code = self._patient
        try:
            self.records.set_archived(pid, archived, self.viewer.username, self.viewer)
        except RecordError as e:
            self.message.content = f"**Not {'archived' if archived else 'restored'}:** {e}"
            return
        self._on_saved(pid)
        self.message.content = f"{'Archived' if archived else 'Restored'} **{code}**."

    def _save(self) -> None:
        self._touch()
        if self._patient is None:
            self.message.content = "**Open a patient first.**"
            return
        pid, code = self._patient
        try:
            age = optional_number(self.age.value, "age", int)
            changes: dict[str, object] = {
                "age": age,
                "sex": self.sex.value,
                "height_cm": optional_number(self.height.value, "height", float),
                "weight_kg": optional_number(self.weight.value, "weight", float),
                "affected_side": self.side.value,
                "diagnosis": self.diagnosis.value,
            }
            self.records.update_patient(pid, changes, self.viewer.username, self.viewer)
        except RecordError as e:
            self.message.content = f"**Not saved:** {e}"
            return
        self._on_saved(pid)
        self.message.content = f"Saved the details of **{code}**."
