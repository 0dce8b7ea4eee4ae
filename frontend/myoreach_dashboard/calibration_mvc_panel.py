"""The MVC step of the calibration tab: one MVC trial per muscle, skip or redo, then stored.

The clinician starts the step, then records the muscles in the order of
:data:`myoreach.channels.CHANNEL_NAMES` ("Record <muscle>": the cue names the muscle and the
manoeuvre, counts down ``get ready`` / ``contract`` / ``relax``, the live quality check runs
on the trial's last 0.5 s), may skip the current muscle or pick one to redo. When every
muscle is recorded or skipped, the per-channel MVC is computed and stored
(:func:`~myoreach.services.calibrations.save_mvc_calibration`) and shown per muscle.
Stopping midway stores nothing.

In-process, the trial is the virtual patient's (:class:`~myoreach_dashboard.calibration_mvc.
MvcTrialRun`); in relay mode, the station's sensor performs it and the relay's EMG is
recorded (:class:`~myoreach_dashboard.calibration_relay.RelayMvcTrialRun`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import viser
from sqlalchemy.orm import Session, sessionmaker

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient import ActivationGrid
from myoreach.patient.protocol import ProtocolSynthesizer
from myoreach.services.calibrations import (
    CalibrationStoreError,
    StoredCalibration,
    latest_mvc,
    save_mvc_calibration,
)
from myoreach_dashboard.calibration_mvc import (
    MVC_MANOEUVRES,
    MvcCalibration,
    MvcTrial,
    MvcTrialRun,
)
from myoreach_dashboard.emg_quality import quality_summary
from myoreach_dashboard.relay_emg import RelayEmgRecorder
from myoreach_dashboard.relay_station import RelayStation, RelayStationError


def stored_markdown(stored: StoredCalibration) -> str:
    """The stored calibration as a markdown table: muscle, MVC [µV]."""
    lines = [
        f"Stored MVC calibration #{stored.id} ({stored.created_at:%Y-%m-%d %H:%M} UTC):",
        "",
        "| muscle | MVC [µV] |",
        "|---|---|",
    ]
    lines += [
        f"| {m.replace('_', ' ')} | {1e6 * v:.1f} |"
        for m, v in zip(CHANNEL_NAMES, stored.mvc, strict=True)
    ]
    return "\n".join(lines)


class MvcPanel:
    """The MVC widgets (call inside the calibration tab's context).

    Args:
        client: the logged-in browser tab.
        factory: database sessions (the patient store).
        patient_id: returns the patient opened on this tab, or None.
        recordings_dir: where the MVC trials are written.
        mains_hz: mains frequency [Hz].
        speedup: trial time per wall-clock time (relay mode: phases shortened by it).
        grid: the virtual patient's activation grid.
        station: the relay station in relay mode, else None (in-process virtual patient).
        busy: returns True while another recording of the tab runs (the protocol).
        reader: the logged-in account: its reads of the stored calibration are audited.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        factory: sessionmaker[Session],
        patient_id: Callable[[], int | None],
        recordings_dir: Path,
        mains_hz: float,
        speedup: float,
        grid: ActivationGrid,
        station: RelayStation | None = None,
        busy: Callable[[], bool] = lambda: False,
        reader: str | None = None,
    ) -> None:
        self._reader = reader
        self._factory = factory
        self._patient_id = patient_id
        self._dir = recordings_dir
        self._mains = mains_hz
        self._speedup = speedup
        self._grid = grid
        self._station = station
        self._busy = busy
        self._lock = threading.Lock()
        self.calibration: MvcCalibration | None = None
        self.trial: MvcTrial | None = None
        self.stored: StoredCalibration | None = None
        self._recorder: RelayEmgRecorder | None = None
        self._synth: ProtocolSynthesizer | None = None
        self._pid: int | None = None
        self._shown_patient: int | None = None
        self._last_wall = 0.0
        gui = client.gui
        gui.add_markdown(
            "**1. MVC per muscle**: a maximal voluntary contraction of each muscle against "
            "resistance (1 s get ready, 3.5 s contract, 1.5 s relax); record, skip or redo each."
        )
        self.start_button = gui.add_button("Start MVC step")
        self.record_button = gui.add_button("Record muscle", disabled=True)
        self.skip_button = gui.add_button("Skip muscle", disabled=True)
        self.redo_choice = gui.add_dropdown(
            "Redo muscle", options=CHANNEL_NAMES, initial_value=CHANNEL_NAMES[0]
        )
        self.redo_button = gui.add_button("Redo", disabled=True)
        self.stop_button = gui.add_button("Stop MVC step", disabled=True)
        self.cue = gui.add_markdown("")
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.quality = gui.add_markdown("")
        self.table = gui.add_markdown("")
        self.start_button.on_click(lambda _: self.start())
        self.record_button.on_click(lambda _: self.record())
        self.skip_button.on_click(lambda _: self.skip())
        self.redo_button.on_click(lambda _: self.redo(self.redo_choice.value))
        self.stop_button.on_click(lambda _: self.stop())

    # --- commands -------------------------------------------------------------------------
    def start(self) -> None:
        """Begin the step for the opened patient (forgets an unfinished one)."""
        pid = self._patient_id()
        if pid is None:
            self.cue.content = "**Open a patient first (Patients tab).**"
            return
        self.stop(notice=False)
        with self._lock:
            self._pid = pid
            self.calibration = MvcCalibration(self._mains)
            self.stored = None
            # the patient's virtual stand-in, as in the protocol (seed = patient id)
            self._synth = ProtocolSynthesizer(1, pid, self._grid, self._mains)
        before = latest_mvc(self._factory, pid, self._reader)
        note = "" if before is None else f" (replaces calibration #{before.id} when saved)"
        self._show(f"MVC step started{note}.")

    def record(self) -> None:
        """Record the current muscle's MVC trial."""
        with self._lock:
            cal = self.calibration
            if cal is None or self.trial is not None or cal.current is None:
                return
            if self._busy():
                self.cue.content = "**The protocol is recording; wait for it to end.**"
                return
            muscle = cal.current
            try:
                self.trial = self._new_trial(muscle)
            except RelayStationError as e:
                self._close_recorder()
                self.cue.content = f"**The station cannot record:** {e}"
                return
            self._last_wall = time.monotonic()
        self._buttons()

    def _new_trial(self, muscle: str) -> MvcTrial:
        if self._station is None:
            assert self._synth is not None
            return MvcTrialRun(muscle, self._synth, self._speedup)
        from myoreach_dashboard.calibration_relay import RelayMvcTrialRun

        self._recorder = self._station.emg_recorder()
        return RelayMvcTrialRun(
            muscle, self._grid, self._mains, self._station, self._recorder,
            scale=1.0 / self._speedup,
        )  # fmt: skip

    def skip(self) -> None:
        """Skip the current muscle (its channel's MVC is estimated)."""
        with self._lock:
            cal = self.calibration
            if cal is None or self.trial is not None or cal.current is None:
                return
            muscle = cal.current
            cal.skip(muscle)
        self._after_change(f"Skipped {muscle.replace('_', ' ')}.")

    def redo(self, muscle: str) -> None:
        """Record ``muscle`` again next."""
        with self._lock:
            cal = self.calibration
            if cal is None or self.trial is not None:
                return
            cal.redo(muscle)
        self._show(f"{muscle.replace('_', ' ')} will be recorded again next.")

    def stop(self, notice: bool = True) -> None:
        """Abandon the step: nothing of it is stored."""
        with self._lock:
            trial, self.trial = self.trial, None
            self.calibration = None
            self._synth = None
            self._shown_patient = None  # show the stored calibration again
        if trial is not None:
            trial.close()
        self._close_recorder()
        if notice:
            self.cue.content = "MVC step stopped; nothing saved."
            self.progress.value = 0.0  # type: ignore[misc]
        self._buttons()

    def _close_recorder(self) -> None:
        rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.close()

    # --- refresh --------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        """A trial is being recorded."""
        return self.trial is not None

    def cue_text(self) -> str | None:
        """The cue line for the patient screen, or None when no trial runs."""
        with self._lock:
            return None if self.trial is None else self.trial.cue().text()

    def update(self) -> None:
        """Advance a running trial by the wall time since the last call; refresh widgets.
        Outside the step, show the stored calibration of a newly opened patient."""
        with self._lock:
            trial, cal = self.trial, self.calibration
            if cal is None:
                self._show_stored()
            if trial is None or cal is None:
                return
            now = time.monotonic()
            cue = trial.step(max(1e-3, now - self._last_wall))
            self._last_wall = now
            self.cue.content = f"## {cue.text()}"
            self.progress.value = 100.0 * trial.fraction  # type: ignore[misc]
            report = trial.quality()
            if report is not None:
                self.quality.content = quality_summary(report)
            if not trial.done:
                return
            self.trial = None
            trial.close()
            ratio = cal.accept(trial.muscle, trial.recording(), trial.scale)
        self._close_recorder()
        self._after_change(f"Recorded {trial.muscle.replace('_', ' ')} (contraction {ratio:.1f}×).")

    def _show_stored(self) -> None:
        pid = self._patient_id()
        if pid == self._shown_patient:
            return
        self._shown_patient = pid
        stored = None if pid is None else latest_mvc(self._factory, pid, self._reader)
        self.table.content = (
            "_No MVC calibration stored for this patient._"
            if stored is None
            else stored_markdown(stored)
        )
        if pid is not None and stored is not None:
            self.stored = stored

    def _after_change(self, message: str) -> None:
        cal = self.calibration
        if cal is not None and cal.complete:
            message += " " + self._save(cal)
        self._show(message)

    def _save(self, cal: MvcCalibration) -> str:
        assert self._pid is not None
        try:
            self.stored = save_mvc_calibration(
                self._factory, self._pid, cal.trials, cal.result(), self._dir,
                actor=self._reader or "dashboard",
            )  # fmt: skip
        except (CalibrationStoreError, ValueError) as e:
            return f"**Not saved:** {e}"
        return f"Saved MVC calibration #{self.stored.id} ({len(self.stored.files)} trials)."

    def _show(self, message: str) -> None:
        cal = self.calibration
        nxt = None if cal is None else cal.current
        if nxt is not None:
            message += (
                f"\n\nNext: **{nxt.replace('_', ' ')}** — ask the patient to "
                f"{MVC_MANOEUVRES[nxt]}, against resistance."
            )
        self.cue.content = message
        self.table.content = "" if cal is None else cal.table_markdown()
        self._buttons()

    def _buttons(self) -> None:
        cal, trial = self.calibration, self.trial
        pending = cal is not None and cal.current is not None and trial is None
        self.record_button.disabled = not pending
        self.skip_button.disabled = not pending
        self.redo_button.disabled = cal is None or trial is not None
        self.stop_button.disabled = cal is None
        nxt = None if cal is None else cal.current
        self.record_button.label = (
            "Record muscle" if nxt is None else f"Record {nxt.replace('_', ' ')}"
        )
