"""Session tab: mode, path, intent source, start/pause/stop, manual steering, live read-outs.

The controls follow the session's state: the plan (mode, path, source, passes) and Start are
enabled only when no session runs, Pause/Resume and Stop only while one does, Reset
emergency stop only while a stop is latched, and the deliberate "Move arm to centre" (a
motion, confirmed in a dialog) only when the arm is free. The metrics shown after a pass
are the ones the station stored for it. "Use today's plan" sets the controls to the session
the open patient's treatment plan prescribes today; a session in the plan's exercise and on
one of its paths is given under the plan (it counts in the adherence). "Session notes" belong
to the runner's current or last session and are saved with it. "Assistance" sets the path
guidance and speed, fixed or adapted to the patient after each pass (the live station runs
it; the line under the status shows each pass's and why it changed). The engineering read-outs
(joint angles, the classifier's probabilities) show only when "Engineering read-outs" is
ticked.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser
import viser.uplot as uplot
from numpy.typing import NDArray

from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.metrics.guide import PATH_TITLES
from myoreach.services.plans import Prescription
from myoreach.tasks import DIRECTION_NAMES, PATH_NAMES
from myoreach.tasks.assistance import assistance_from, describe
from myoreach_dashboard.assistance_inputs import AssistanceInputs
from myoreach_dashboard.formatting import metrics_comparison, probabilities_bar
from myoreach_dashboard.plan_panel import week_text
from myoreach_dashboard.records import PatientRecords, RecordError, Viewer
from myoreach_dashboard.runner import RunnerError, SessionPlan, SessionRunner
from myoreach_dashboard.station import StationState
from myoreach_dashboard.station_runner import StationSessionRunner

Runner = SessionRunner | StationSessionRunner

#: Exercises in words → the stored mode.
MODE_LABELS: dict[str, str] = {
    "robot moves, patient steers (open loop)": "open-loop",
    "patient moves with the robot (closed loop)": "closed-loop",
}
#: Who steers the arm in words → the runner's intent source.
SOURCE_LABELS: dict[str, str] = {
    "virtual patient": "virtual",
    "you, with the arrow buttons": "manual",
    "you, through the EMG classifier": "chain",
}
ARROWS = ("rest", "↑", "↗", "→", "↘", "↓", "↙", "←", "↖")
#: Labels of the manual steering buttons, class 0..8.
STEER_OPTIONS: tuple[str, ...] = tuple(f"{k} {a}" for k, a in enumerate(ARROWS))
#: EMG display: envelope window [samples] and shown history [envelope points].
EMG_WINDOW = 40
EMG_HISTORY = 150
_COLORS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#000000",
)  # fmt: skip


class EmgEnvelopeBuffer:
    """Rolling RMS envelope of the 11 channels for display, in [mV], EMG_HISTORY points.

    Fed every control period with the station's latest chunk; not thread-safe by itself.
    """

    def __init__(self) -> None:
        self.values = np.zeros((EMG_HISTORY, len(CHANNEL_NAMES)))
        self._pending = np.zeros((0, len(CHANNEL_NAMES)))

    def push(self, chunk: NDArray[np.float32]) -> None:
        """Append a chunk (n_samples, 11) [V]; every EMG_WINDOW samples add one point."""
        self._pending = np.vstack([self._pending, chunk.astype(np.float64)])
        n = self._pending.shape[0] // EMG_WINDOW
        if n == 0:
            return
        blocks = self._pending[: n * EMG_WINDOW].reshape(n, EMG_WINDOW, -1)
        self._pending = self._pending[n * EMG_WINDOW :]
        rms_mv = 1e3 * np.sqrt(np.mean(blocks**2, axis=1))
        self.values = np.vstack([self.values, rms_mv])[-EMG_HISTORY:]

    def uplot_data(self) -> tuple[NDArray[np.float64], ...]:
        """(time axis [s], channel 0, ..., channel 10) for ``add_uplot``."""
        t = (np.arange(EMG_HISTORY) - EMG_HISTORY + 1) * EMG_WINDOW / EMG_FS
        return (t, *(self.values[:, c].copy() for c in range(self.values.shape[1])))


def plan_line(rx: Prescription | None) -> str:
    """Markdown line of today's prescribed session (empty: no plan covers today)."""
    if rx is None:
        return "_No treatment plan covers today._"
    mode = next(k for k, v in MODE_LABELS.items() if v == rx.mode)
    passes = f"{rx.passes} pass" + ("" if rx.passes == 1 else "es")
    path = PATH_TITLES.get(rx.path, rx.path)
    line = f"Today's plan: **{path}**, {mode}, {passes} ({week_text(rx)})"
    if rx.assistance is not None:
        line += f"; assistance: {describe(assistance_from(rx.assistance))}"
    return line


def assistance_lines(adaptive: bool, passes: dict[int, tuple[float, float, str]]) -> str:
    """The session's path guidance and speed, pass by pass, and why each changed."""
    if not passes:
        return ""
    kind = "adapts to the patient" if adaptive else "fixed"
    lines = [f"**Assistance** ({kind}):"]
    for index in sorted(passes):
        guidance, speed, note = passes[index]
        why = f" ({note.split(':')[0]})" if note else ""
        lines.append(f"pass {index + 1}: guidance {100 * guidance:.0f} %, speed ×{speed:.2f}{why}")
    return "  \n".join(lines)


def host_status_text(runner: Runner) -> str:
    """Markdown line of the host's models for the runner's session (live station only):
    which model serves each region, or the host's error in bold (no intents: the arm
    rests)."""
    if not isinstance(runner, StationSessionRunner) or runner.session_id is None:
        return ""
    st = runner.host_status()
    if st is None:
        waiting = runner.status in ("running", "paused")
        return "_Classifier: waiting for the host to load the patient's models…_" if waiting else ""
    if st.state == "error":
        return f"**Classifier not running: {st.message}**"
    if st.state == "loading":
        return f"_Classifier: {st.message}…_"
    borrowed = [n for n in st.notes if "nearest" in n]
    extra = "".join(f"  \n_{n}_" for n in borrowed)
    return f"Classifier: {st.message}{extra}"


class SessionPanel:
    """Builds the session widgets in ``client``'s GUI (call inside a tab context).

    Args:
        client: the logged-in browser tab.
        runner: the station's session runner (shared by all clinicians).
        records: the patient store (previous sessions for the comparison).
        patient_id: returns the patient opened on this tab, or None.
        clinician_id: the logged-in clinician's id.
        touch: called on every interaction (resets the idle timer).
        actor: the logged-in account's name (for the audit log).
        viewer: the logged-in account: its reads of the patient's earlier passes (the
            comparison) are audited, and only its care teams' patients are compared.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        runner: Runner,
        records: PatientRecords,
        patient_id: Callable[[], int | None],
        clinician_id: int,
        touch: Callable[[], None],
        actor: str = "dashboard",
        viewer: Viewer | None = None,
    ) -> None:
        self._viewer = viewer
        self.runner = runner
        self.records = records
        self._patient_id = patient_id
        self._clinician_id = clinician_id
        self._actor = actor
        self._touch = touch
        self._shown: tuple[int | None, int] = (None, 0)
        """(session id, passes) whose metrics are shown; a new session's replace them."""
        gui = client.gui
        self.patient_label = gui.add_markdown("_No patient opened (Patients tab)._")
        self.plan_line = gui.add_markdown("")
        self.use_plan_button = gui.add_button(
            "Use today's plan", disabled=True,
            hint="Sets the exercise, path and passes the patient's treatment plan prescribes "
            "today; the session counts towards the plan.",
        )  # fmt: skip
        self._rx: Prescription | None = None
        """The prescription of the open patient's plan today (None: no plan covers today)."""
        self._plan_paths: tuple[str, ...] = ()
        self._plan_key: tuple[int | None, int | None, str] | None = None
        """(patient, session, status) the plan line was read for."""
        self.mode = gui.add_dropdown(
            "Exercise", options=tuple(MODE_LABELS),
            hint="Open loop: the hand holds a fixed grip and the robot moves as the muscles "
            "steer it. Closed loop: the hand moves with the handle, helped by the robot.",
        )  # fmt: skip
        self.path = gui.add_dropdown("Path", options=PATH_NAMES)
        self.source = gui.add_dropdown(
            "Who steers", options=tuple(SOURCE_LABELS),
            hint="The virtual patient (a simulated patient's muscles), or you: 'be the "
            "patient' with the arrow buttons or the keyboard, directly or through the EMG "
            "classifier trained in the Calibration tab",
        )  # fmt: skip
        self.n_trials = gui.add_number(
            "Passes", initial_value=1, min=1, max=20, step=1,
            hint="How many times the patient goes round the path in this session",
        )  # fmt: skip
        self.assistance = AssistanceInputs(gui)
        self.start_button = gui.add_button("Start session", color="green", icon=None)
        self.pause_button = gui.add_button("Pause / resume", disabled=True)
        self.stop_button = gui.add_button("Stop session", disabled=True)
        self.reset_button = gui.add_button(
            "Reset emergency stop", disabled=True,
            hint="Clears a latched emergency or protective stop; the arm does not move.",
        )  # fmt: skip
        self.home_button = gui.add_button(
            "Move arm to centre", hint="Brings the handle to the workspace centre (asks first)."
        )
        self.steer = gui.add_button_group("Steer", options=STEER_OPTIONS)
        self.message = gui.add_markdown("")
        self.host = gui.add_markdown("")
        self.status = gui.add_markdown("")
        self.assistance_line = gui.add_markdown("")
        self.metrics = gui.add_markdown("")
        self.session_notes = gui.add_text(
            "Session notes", "", multiline=True,
            hint="How the patient felt, what you changed; kept with the session and printed "
            "in its report",
        )  # fmt: skip
        self.save_notes_button = gui.add_button("Save session notes", disabled=True)
        self.notes_message = gui.add_markdown("")
        self._notes_for: int | None = None
        """The session the notes field belongs to (the runner's current or last one)."""
        self.engineering = gui.add_checkbox(
            "Engineering read-outs", initial_value=False,
            hint="The arm's joint angles and the classifier's probability of each direction",
        )  # fmt: skip
        self.joints = gui.add_markdown("", visible=False)
        self.probabilities = gui.add_markdown("", visible=False)
        self.emg_plot = gui.add_uplot(
            EmgEnvelopeBuffer().uplot_data(),
            (
                uplot.Series(label="t [s]"),
                *(
                    uplot.Series(label=name.replace("_", " "), stroke=_COLORS[i], width=1)
                    for i, name in enumerate(CHANNEL_NAMES)
                ),
            ),
            title="EMG RMS envelope [mV]",
            # session seconds, not dates (uPlot reads an x scale as UNIX time by default)
            scales={"x": uplot.Scale(time=False)},
            axes=(uplot.Axis(label="time [s]"), uplot.Axis(label="mV")),
            aspect=1.6,
        )

        self._client = client
        self.start_button.on_click(lambda _: self._command(self._start))
        self.pause_button.on_click(lambda _: self._command(self._pause_resume))
        self.stop_button.on_click(lambda _: self._command(runner.stop))
        self.reset_button.on_click(lambda _: self._command(runner.reset))
        self.home_button.on_click(lambda _: self._confirm_home())
        self.use_plan_button.on_click(lambda _: self._command(self._use_plan))
        self.save_notes_button.on_click(lambda _: self._command(self._save_notes))
        self.steer.on_click(lambda e: self._command(lambda: self._steer(e.target.value)))
        self._plan_inputs = (
            self.mode, self.path, self.source, self.n_trials, self.start_button,
            self.use_plan_button, *self.assistance.handles,
        )  # fmt: skip

    def _confirm_home(self) -> None:
        """Moving the arm is a motion: the clinician confirms it in a dialog first."""
        self._touch()
        with self._client.gui.add_modal("Move the arm to the centre?") as modal:
            self._client.gui.add_markdown(
                "The robot will bring the handle to the workspace centre at its homing speed "
                "(0.1 m/s). Make sure the patient's hand is free or relaxed on the handle."
            )
            go = self._client.gui.add_button("Move now", color="orange")
            cancel = self._client.gui.add_button("Cancel")

        def move(_: object) -> None:
            modal.close()
            self._command(self.runner.move_home)

        go.on_click(move)
        cancel.on_click(lambda _: modal.close())

    def _enable(self, status: str, safety: str) -> None:
        """Controls follow the session's state (see the module docstring)."""
        active = status in ("running", "paused")
        stopped = safety == "emergency_stop"
        for handle in self._plan_inputs:
            disabled = (
                active
                or (handle is self.start_button and stopped)
                or (handle is self.use_plan_button and self._rx is None)
            )
            if handle.disabled != disabled:
                handle.disabled = disabled
        for handle, disabled in (
            (self.pause_button, not active),
            (self.stop_button, not active),
            (self.reset_button, active or not stopped),
            (self.home_button, active or stopped),
        ):
            if handle.disabled != disabled:
                handle.disabled = disabled
        steering = active and self.source.value != "virtual patient"
        if self.steer.visible != steering:
            self.steer.visible = steering

    def _command(self, action: Callable[[], object]) -> None:
        self._touch()
        try:
            action()
        except RunnerError as e:
            self.message.content = f"**{e}**"
            return
        self.message.content = ""

    def _start(self) -> None:
        pid = self._patient_id()
        if pid is None:
            raise RunnerError("open a patient first (Patients tab)")
        mode = MODE_LABELS[self.mode.value]
        rx = self._rx
        # a session in the plan's exercise, on one of its paths, counts towards the plan
        fits = rx is not None and mode == rx.mode and self.path.value in self._plan_paths
        try:
            assistance = self.assistance.value()
        except ValueError as e:
            raise RunnerError(f"assistance: {e}") from e
        plan = SessionPlan(
            patient_id=pid,
            clinician_id=self._clinician_id,
            mode=mode,  # type: ignore[arg-type]
            path=self.path.value,
            n_trials=int(self.n_trials.value),
            source=SOURCE_LABELS[self.source.value],  # type: ignore[arg-type]
            actor=self._actor,
            plan_id=rx.plan_id if fits and rx is not None else None,
            assistance=assistance,
        )
        self.metrics.content = ""
        self.runner.start(plan)

    def _use_plan(self) -> None:
        """Set the controls to today's prescribed session."""
        rx = self._rx
        if rx is None:
            raise RunnerError("no treatment plan covers today (Patients tab, Treatment plan)")
        self.mode.value = next(k for k, v in MODE_LABELS.items() if v == rx.mode)  # type: ignore[misc]
        self.path.value = rx.path  # type: ignore[misc,assignment]  # viser: a path name
        self.n_trials.value = rx.passes  # type: ignore[misc]
        self.assistance.set(rx.assistance)

    def _save_notes(self) -> None:
        sid = self._notes_for
        if sid is None:
            raise RunnerError("no session yet: notes belong to a session")
        try:
            self.records.set_session_notes(sid, self.session_notes.value, self._actor,
                                           self._viewer)  # fmt: skip
        except RecordError as e:
            raise RunnerError(f"notes not saved: {e}") from e
        self.notes_message.content = f"Saved the notes of session #{sid}."

    def plan_changed(self) -> None:
        """A plan was prescribed or ended: re-read today's plan at the next update."""
        self._plan_key = None

    def _refresh_plan(self, patient_id: int | None) -> None:
        """Read the open patient's prescription for today (audited) into the plan line."""
        self._rx, self._plan_paths = None, ()
        if patient_id is None:
            self.plan_line.content = ""
            return
        try:
            t = self.records.treatment(patient_id, self._viewer)
        except RecordError:
            self.plan_line.content = ""
            return
        self._rx = t.prescription
        self._plan_paths = t.plan.paths if t.plan is not None else ()
        self.plan_line.content = plan_line(t.prescription)

    def _pause_resume(self) -> None:
        if self.runner.status == "paused":
            self.runner.resume()
        else:
            self.runner.pause()

    def _steer(self, label: str) -> None:
        self.runner.set_manual_intent(STEER_OPTIONS.index(label))

    def update(
        self,
        state: StationState,
        emg: tuple[NDArray[np.float64], ...],
        patient_code: str | None,
    ) -> None:
        """Refresh the live read-outs (called at the UI rate); ``emg`` as for ``add_uplot``."""
        r = self.runner
        self.patient_label.content = (
            f"Patient **{patient_code}**" if patient_code else "_No patient opened (Patients tab)._"
        )
        status, n_done, progress = r.snapshot()
        key = (self._patient_id(), r.session_id, status)
        if key != self._plan_key:  # another patient, or a session started or ended
            self._plan_key = key
            self._refresh_plan(key[0])
        if r.session_id != self._notes_for:  # a new session: its notes start empty
            self._notes_for = r.session_id
            self.session_notes.value = ""  # type: ignore[misc]  # viser's setter
            self.notes_message.content = ""
            self.save_notes_button.disabled = r.session_id is None
        self._enable(status, state.safety)
        self.host.content = host_status_text(r)
        x, y = state.handle_xy
        safety = "**EMERGENCY STOP**" if state.safety == "emergency_stop" else state.safety
        why = ""
        if isinstance(r, StationSessionRunner) and status == "paused" and r.pause_reason:
            why = f" ({r.pause_reason})"
        elif status == "finished" and r.end_reason:
            why = f" ({r.end_reason})"
        gaps = r.gaps() if isinstance(r, StationSessionRunner) else []
        gap_line = ""
        if gaps:
            lost = sum(g.duration_s for g in gaps)
            gap_line = (f"  \n**Data not recorded: {len(gaps)} gap(s), {lost:.2f} s of EMG** "
                        f"(last at t = {gaps[-1].t:.1f} s; stored with the session and marked "
                        "in its export)")  # fmt: skip
        n_plan = r.plan.n_trials if r.plan is not None else 1
        current = min(n_done + (status in ("running", "paused")), n_plan)
        self.status.content = (
            f"Session: **{status}**{why} · pass {current} of {n_plan}"
            f" · progress {100 * progress:.0f} %  \n"
            f"Cursor x = {x:+.3f} m, y = {y:+.3f} m  \n"
            f"Intent: **{state.intent} {DIRECTION_NAMES[state.intent]}** · safety: {safety}"
            f"{gap_line}"
        )
        self.assistance_line.content = (
            assistance_lines(r.adaptive, r.assistance) if isinstance(r, StationSessionRunner)
            else ""
        )  # fmt: skip
        engineering = self.engineering.value
        for handle in (self.joints, self.probabilities):
            if handle.visible != engineering:
                handle.visible = engineering
        if engineering:
            self.joints.content = f"Joints q [rad]: {' '.join(f'{v:+.2f}' for v in state.q)}"
            self.probabilities.content = probabilities_bar(state.probabilities, state.intent)
        self.emg_plot.data = emg
        shown = (r.session_id, len(r.results))
        if r.results and shown != self._shown and r.plan:
            self._shown = shown
            try:  # the read is audited; another team's patient shows no comparison
                detail = self.records.detail(r.plan.patient_id, self._viewer)
                previous = [t for t in detail.trials if t.session_id != r.session_id]
            except RecordError:
                previous = []
            last = r.results[-1]
            self.metrics.content = metrics_comparison(
                last.metrics, previous, r.plan.path, r.plan.mode, last.status
            )
