"""Treatment plan folder of the Patients tab: the open patient's plan, its adherence week by
week, and a form to prescribe the next one (rules: :mod:`myoreach.services.plans`)."""

from __future__ import annotations

from collections.abc import Callable
from datetime import date, timedelta

import viser

from myoreach.metrics.guide import MODE_NAMES, PATH_TITLES
from myoreach.services.plans import (
    MAX_PASSES_PER_SESSION,
    MAX_SESSIONS_PER_WEEK,
    PlanFields,
    Prescription,
    utc_today,
)
from myoreach.tasks import PATH_NAMES
from myoreach.tasks.assistance import assistance_from, describe
from myoreach_dashboard.assistance_inputs import AssistanceInputs
from myoreach_dashboard.form_fields import act, parse_day
from myoreach_dashboard.records import PatientRecords, RecordError, Treatment, Viewer

#: Default length of a new plan [days]: four weeks.
DEFAULT_PLAN_DAYS = 28


def _plural(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def dose_text(f: PlanFields) -> str:
    """``3 sessions a week of 2 passes; exercise: The patient moves with the robot (closed
    loop); paths in turn: Circle → Wave, two periods; assistance: …``."""
    paths = " → ".join(PATH_TITLES.get(p, p) for p in f.paths)
    return (
        f"{_plural(f.sessions_per_week, 'session', 'sessions')} a week of "
        f"{_plural(f.passes_per_session, 'pass', 'passes')}; "
        f"exercise: {MODE_NAMES.get(f.mode, f.mode)}; paths in turn: {paths}; "
        f"assistance: {describe(assistance_from(f.assistance))}"
    )


def week_text(rx: Prescription) -> str:
    """``session 2 of 3 this week`` or ``this week's 3 sessions are done``."""
    if rx.week_dose_met:
        return f"this week's {rx.sessions_planned_this_week} sessions are done"
    return f"session {rx.sessions_done_this_week + 1} of {rx.sessions_planned_this_week} this week"


def treatment_markdown(t: Treatment) -> str:
    """The plan of the day in words: dose, dates, today's session, adherence by week."""
    if t.plan is None or t.adherence is None:
        line = "_No treatment plan covers today._"
        if t.next_plan is not None:
            line += f" Next plan from {t.next_plan.start_date}: {dose_text(t.next_plan)}."
        return line
    f, a = t.plan, t.adherence
    lines = [f"**Plan {f.start_date} to {f.end_date}**: {dose_text(f)}."]
    if f.goal:
        lines.append(f"Goal: {f.goal}")
    rx = t.prescription
    if rx is not None:
        path = PATH_TITLES.get(rx.path, rx.path)
        lines.append(
            f"Today: **{path}**, {_plural(rx.passes, 'pass', 'passes')} ({week_text(rx)})."
        )
    if a.ratio is None:
        lines.append("Adherence: no plan week has ended yet.")
    else:
        lines.append(
            f"Adherence: **{a.ratio:.0%}** ({a.sessions_done_to_date} of "
            f"{a.sessions_planned_to_date} prescribed sessions took place in the weeks that "
            "have ended)."
        )
    rows = ["| Week | Days | Sessions | Passes |", "|---|---|---|---|"]
    for w in a.weeks:
        if w.state == "coming":
            continue
        now = " (this week)" if w.state == "current" else ""
        rows.append(
            f"| {w.index + 1}{now} | {w.start:%d %b} – {w.end:%d %b} | "
            f"{w.sessions_done} of {w.sessions_planned} | {w.passes_done} of {w.passes_planned} |"
        )
    return "  \n".join(lines) + "\n\n" + "\n".join(rows)


class PlanPanel:
    """Builds the plan widgets in ``client``'s GUI (call inside the Patients tab).

    Args:
        client: the logged-in browser tab.
        records: the patient store.
        touch: called on every interaction (resets the idle timer).
        viewer: the logged-in account (care-team rule; its reads are audited).
        today: the day plans are counted in (default: today, UTC).
        on_change: called after a plan was prescribed or ended (the Session tab re-reads
            today's plan).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        records: PatientRecords,
        touch: Callable[[], None],
        viewer: Viewer,
        today: Callable[[], date] | None = None,
        on_change: Callable[[], None] = lambda: None,
    ) -> None:
        self._on_change = on_change
        self.records = records
        self.viewer = viewer
        self._touch = touch
        self._today = today or utc_today
        self._patient: tuple[int, str] | None = None
        self._treatment: Treatment | None = None
        gui = client.gui
        with gui.add_folder("Treatment plan", expand_by_default=False):
            self.summary = gui.add_markdown("_Open a patient to see the treatment plan._")
            self.end_button = gui.add_button(
                "End plan today", disabled=True,
                hint="Today becomes the plan's last day; its sessions and adherence stay.",
            )  # fmt: skip
            self.mode = gui.add_dropdown("Plan exercise", options=tuple(MODE_NAMES.values()))
            self.paths = {
                p: gui.add_checkbox(f"Path: {PATH_TITLES.get(p, p)}", initial_value=p == "circle")
                for p in PATH_NAMES
            }
            self.per_week = gui.add_number(
                "Sessions a week", initial_value=3, min=1, max=MAX_SESSIONS_PER_WEEK, step=1
            )
            self.passes = gui.add_number(
                "Passes a session", initial_value=3, min=1, max=MAX_PASSES_PER_SESSION, step=1
            )
            self.start = gui.add_text("First day", "", hint="YYYY-MM-DD (empty: today)")
            self.end = gui.add_text(
                "Last day", "", hint=f"YYYY-MM-DD (empty: {DEFAULT_PLAN_DAYS} days from the first)"
            )
            self.goal = gui.add_text("Goal", "", hint="What the plan works towards (optional)")
            self.assistance = AssistanceInputs(gui, "Plan ")
            self.prescribe_button = gui.add_button("Prescribe plan", disabled=True)
            self.message = gui.add_markdown("")
        self.prescribe_button.on_click(lambda _: self._interact(self._prescribe))
        self.end_button.on_click(lambda _: self._interact(self._end))

    def _interact(self, action: Callable[[], None]) -> None:
        act(self._touch, self.message, action)

    def show(self, patient_id: int, code: str) -> None:
        """Show the plan of ``patient_id`` (code ``code``) covering today."""
        self._patient = (patient_id, code)
        self._treatment = self.records.treatment(patient_id, self.viewer, self._today())
        self.summary.content = f"Patient **{code}**  \n" + treatment_markdown(self._treatment)
        self.prescribe_button.disabled = False
        self.end_button.disabled = self._treatment.plan_id is None

    def _fields(self) -> PlanFields:
        modes = {name: m for m, name in MODE_NAMES.items()}
        first = parse_day(self.start.value, "the first day") or self._today()
        last = parse_day(self.end.value, "the last day") or first + timedelta(
            days=DEFAULT_PLAN_DAYS - 1
        )
        try:
            assistance = self.assistance.value()
        except ValueError as e:
            raise RecordError(f"assistance: {e}") from e
        return PlanFields(
            mode=modes[self.mode.value],
            paths=tuple(p for p, box in self.paths.items() if box.value),
            sessions_per_week=int(self.per_week.value),
            passes_per_session=int(self.passes.value),
            start_date=first,
            end_date=last,
            goal=self.goal.value,
            assistance=assistance,
        )

    def _prescribe(self) -> None:
        if self._patient is None:
            raise RecordError("open a patient first")
        pid, code = self._patient
        f = self._fields()
        self.records.prescribe_plan(pid, f, self.viewer.username, self.viewer)
        self._on_change()
        self.show(pid, code)
        self.message.content = (
            f"Prescribed for **{code}** from {f.start_date} to {f.end_date}: {dose_text(f)}."
        )

    def _end(self) -> None:
        t = self._treatment
        if self._patient is None or t is None or t.plan_id is None:
            raise RecordError("no plan covers today")
        pid, code = self._patient
        today = self._today()
        self.records.end_plan(pid, t.plan_id, today, self.viewer.username, self.viewer)
        self._on_change()
        self.show(pid, code)
        self.message.content = f"The plan of **{code}** ends today ({today})."
