"""Calibration tab: MVC per muscle, the isometric protocol with on-screen cues, live EMG quality,
L/M/R training.

First the MVC step (:class:`~myoreach_dashboard.calibration_mvc_panel.MvcPanel`), then the
protocol. Both run in the UI thread's refresh (``update``). In-process (``sim`` and
``kinematic`` stations) the EMG is the in-process virtual patient's, pushing as cued, at
``speedup`` × real time (1 in clinic; more for demonstrations). In relay mode (a
:class:`~myoreach_dashboard.relay_station.RelayStation`) the cues drive the station's sensor
and the EMG that arrives over the relay is recorded
(:mod:`myoreach_dashboard.calibration_relay`); the sensor runs in real time, so ``speedup``
shortens the phases. Training runs in its own thread so the GUI stays live; each region's
model is then registered in the models registry as the patient's active model of that region
(what the live host loads). A region whose protocol recordings all followed a stored MVC step
is trained on windows divided by it (the "Divide by the MVC step" checkbox, on by default).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser
from numpy.typing import NDArray
from sqlalchemy.orm import Session, sessionmaker

from myoreach.patient import ActivationGrid
from myoreach.patient.protocol import FORCE_LEVELS, PHASE_DURATION, REGION_NAMES
from myoreach.recording import Recording
from myoreach.services.calibrations import StoredCalibration, latest_mvc
from myoreach.tasks import DIRECTION_NAMES
from myoreach_dashboard.calibration import (
    QUALITY_WINDOW,
    ProtocolRun,
    RegionModel,
    mvc_plan,
    train_region_models,
)
from myoreach_dashboard.calibration_mvc import percent_mvc, percent_mvc_line
from myoreach_dashboard.calibration_mvc_panel import MvcPanel
from myoreach_dashboard.calibration_relay import RelayProtocolRun
from myoreach_dashboard.emg_quality import quality_summary
from myoreach_dashboard.protocol_cues import patient_instruction
from myoreach_dashboard.records import PatientRecords, RecordError
from myoreach_dashboard.relay_emg import RelayEmgRecorder
from myoreach_dashboard.relay_station import RelayStation, RelayStationError
from myoreach_dashboard.station import StationView
from myoreach_models.model_choice import STATION_ARCH, wizard_choices
from myoreach_models.registry import ModelRegistry, RegistryError, hash_files


def confusion_markdown(model: RegionModel) -> str:
    """Accuracy with its 95 % interval and the number of held-out windows it is measured on,
    and the 9 × 9 confusion matrix (rows true class, columns predicted)."""
    head = "| true \\ pred | " + " | ".join(str(k) for k in range(9)) + " |"
    low, high = model.interval
    lines = [
        f"**Region {model.region}** ({model.arch}): accuracy {100 * model.accuracy:.1f} % "
        f"(95 % interval {100 * low:.1f}–{100 * high:.1f} %) on {model.n_held_out} held-out "
        f"windows, the last 20 % of every cue hold ({model.n_windows} windows recorded)",
        "",
        head,
        "|" + "---|" * 10,
    ]
    for k, row in enumerate(model.confusion):
        lines.append(f"| {k} {DIRECTION_NAMES[k]} | " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines)


class CalibrationPanel:
    """Builds the calibration widgets in ``client``'s GUI (call inside a tab context).

    Args:
        client: the logged-in browser tab.
        records: patient store (recordings are registered there).
        patient_id: returns the patient opened on this tab, or None.
        recordings_dir: where protocol recordings are written.
        mains_hz: mains frequency for the quality check [Hz].
        speedup: protocol time per wall-clock time.
        touch: called on every interaction (resets the idle timer).
        grid: the virtual patient's activation grid.
        registry: where trained models are registered (``None``: not registered).
        on_trained: called with the trained models (after registration).
        station: the dashboard's station; a :class:`RelayStation` puts the wizard in relay
            mode (cues drive the station's sensor, the relay's EMG is recorded).
        session_factory: database sessions for the MVC calibration (default: the store's).
        reader: the logged-in account: its reads of the stored calibration are audited.
        patient_code: returns the code of the patient opened on this tab (shown at the top).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        records: PatientRecords,
        patient_id: Callable[[], int | None],
        recordings_dir: Path,
        mains_hz: float,
        speedup: float,
        touch: Callable[[], None],
        grid: ActivationGrid,
        registry: ModelRegistry | None = None,
        on_trained: Callable[[list[RegionModel]], None] | None = None,
        station: StationView | RelayStation | None = None,
        session_factory: sessionmaker[Session] | None = None,
        reader: str | None = None,
        patient_code: Callable[[], str | None] = lambda: None,
    ) -> None:
        self._reader = reader
        self._patient_code = patient_code
        self.records = records
        self._patient_id = patient_id
        self._dir = recordings_dir
        self._mains = mains_hz
        self._speedup = speedup
        self._touch = touch
        self._on_trained = on_trained
        self._grid = grid
        self._registry = registry
        self.registered: dict[str, int] = {}
        self._paths: dict[int, dict[str, list[Path]]] = {}
        self._lock = threading.Lock()
        self.relay = station if isinstance(station, RelayStation) else None
        self._recorder: RelayEmgRecorder | None = None
        self.run: ProtocolRun | RelayProtocolRun | None = None
        self._run_patient: int | None = None
        self._last_wall = 0.0
        self.recordings: dict[int, dict[str, list[Recording]]] = {}
        #: patient → region → the MVC calibration in effect at each recording's start
        self.recording_mvc: dict[int, dict[str, list[StoredCalibration | None]]] = {}
        self._run_mvc: StoredCalibration | None = None
        self.models: list[RegionModel] = []
        self._training: threading.Thread | None = None
        gui = client.gui
        self.patient_label = gui.add_markdown("_No patient opened (Patients tab)._")
        self._shown_code: str | None = None
        if self.relay is not None:
            gui.add_markdown("_Relay mode: the station's patient performs the cues._")
        # PatientRecords keeps its session factory private; the MVC store needs the same one
        factory = session_factory or records.session_factory
        self._factory = factory
        self._mvc_ref: NDArray[np.float64] | None = None
        self.mvc = MvcPanel(
            client, factory, patient_id, recordings_dir, mains_hz, speedup, grid,
            station=self.relay, busy=lambda: self.run is not None, reader=reader,
        )  # fmt: skip
        gui.add_markdown(
            "**2. Isometric protocol** (paper 3.2): 17 phases of 5 s, cues 0,1,0,2,…,0,8,0, "
            "hand at the centre of one region, one force level."
        )
        self.region = gui.add_dropdown("Region", options=REGION_NAMES, initial_value="M")
        self.force = gui.add_dropdown(
            "Force [N]", options=tuple(f"{f:g}" for f in FORCE_LEVELS), initial_value="10"
        )
        self.start_button = gui.add_button("Start protocol")
        self.stop_button = gui.add_button("Stop protocol")
        self.cue = gui.add_markdown("")
        self.progress = gui.add_progress_bar(0.0)
        self.quality = gui.add_markdown("")
        self.recorded = gui.add_markdown("")
        self.normalise = gui.add_checkbox(
            "Divide by the MVC step",
            initial_value=True,
            hint="Train on fractions of the MVC step stored before each recording; live, the "
            "host divides by the patient's latest MVC step.",
        )
        self.arch = gui.add_dropdown(
            "Model",
            options=wizard_choices(),
            initial_value=STATION_ARCH,
            hint=f"{STATION_ARCH} is recommended: the most accurate in our measurements that "
            "decides in time and trains in seconds (docs/classifiers.md). Networks train for "
            "minutes.",
        )
        self.train_button = gui.add_button("Train models (L/M/R)")
        self.train_progress = gui.add_progress_bar(0.0, animated=False)
        self.results = gui.add_markdown("")
        self.start_button.on_click(lambda _: self._act(self._start))
        self.stop_button.on_click(lambda _: self._act(self._stop))
        self.train_button.on_click(lambda _: self._act(self._train))
        for button in (
            self.mvc.start_button, self.mvc.record_button, self.mvc.skip_button,
            self.mvc.redo_button, self.mvc.stop_button,
        ):  # fmt: skip
            button.on_click(lambda _: self._touch())

    def _act(self, action: Callable[[], None]) -> None:
        self._touch()
        action()

    def _start(self) -> None:
        pid = self._patient_id()
        if pid is None:
            self.cue.content = "**Open a patient first (Patients tab).**"
            return
        if self.mvc.recording:
            self.cue.content = "**An MVC trial is recording; wait for it to end.**"
            return
        stored = latest_mvc(self._factory, pid, self._reader)
        with self._lock:
            if self.run is not None:
                return
            region, force = self.region.value, float(self.force.value)
            if self.relay is None:
                # the patient's own virtual stand-in: same subject profile every time
                self.run = ProtocolRun(region, force, self._mains, self._grid, seed=pid)
            else:
                self._recorder = self.relay.emg_recorder()
                try:
                    self.run = RelayProtocolRun(
                        region, force, self._mains, self.relay, self._recorder,
                        phase_duration=PHASE_DURATION / self._speedup,
                    )  # fmt: skip
                except RelayStationError as e:
                    self._end_run()
                    self.cue.content = f"**The station cannot record:** {e}"
                    return
            self._run_patient = pid
            self._run_mvc = stored
            self._last_wall = time.monotonic()
            self._mvc_ref = None if stored is None else stored.mvc

    def _end_run(self) -> None:
        """Release the station (relay mode) and the EMG capture of the finished run."""
        run, self.run = self.run, None
        if isinstance(run, RelayProtocolRun):
            run.close()
        rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.close()

    def _stop(self) -> None:
        with self._lock:
            self._end_run()
        self.cue.content = "Protocol stopped; nothing saved."

    def _train(self) -> None:
        pid = self._patient_id()
        if pid is None or not self.recordings.get(pid):
            self.results.content = "**Record the protocol in at least one region first.**"
            return
        if self._training is not None and self._training.is_alive():
            return
        with self._lock:  # copies: a protocol ending meanwhile must not change what is trained
            recs = {r: list(v) for r, v in self.recordings[pid].items()}
            cals = {r: list(v) for r, v in self.recording_mvc.get(pid, {}).items()}
            paths = {r: list(v) for r, v in self._paths.get(pid, {}).items()}
        refs, how = mvc_plan(recs, cals, bool(self.normalise.value))
        arch = str(self.arch.value)

        def work() -> None:
            def report(fraction: float, message: str) -> None:
                self.train_progress.value = 100.0 * fraction  # type: ignore[misc]
                self.results.content = f"_{message} …_"

            try:
                self.models = train_region_models(
                    recs, progress=report, mains_hz=self._mains, mvc=refs, arch=arch
                )
            except ValueError as e:
                self.results.content = f"**Training failed:** {e}"
                return
            text = "\n\n".join([*how, *(confusion_markdown(m) for m in self.models)])
            self.results.content = text + "\n\n" + self._register(pid, self.models, paths)
            if self._on_trained is not None:
                self._on_trained(self.models)

        self._training = threading.Thread(target=work, name="dashboard-train", daemon=True)
        self._training.start()

    def _register(self, pid: int, models: list[RegionModel], paths: dict[str, list[Path]]) -> str:
        """Register each region's model as the patient's active one, with the hash of its
        recordings' files (region → ``paths``); a markdown line."""
        if self._registry is None:
            return "_Models not registered (no registry)._"
        ids: dict[str, int] = {}
        try:
            for m in models:
                if m.classifier is None:
                    continue
                files = paths.get(m.region, [])
                ids[m.region] = self._registry.register(
                    m.classifier,
                    patient_id=pid,
                    region=m.region,
                    training_data_hash=hash_files(files) if files else "",
                    accuracies={"validation": m.accuracy, "n_windows": m.n_windows},
                )
        except (RegistryError, OSError, ValueError) as e:
            return f"**Registering the models failed:** {e}"
        self.registered = ids
        listed = ", ".join(f"{r}: model {i}" for r, i in ids.items())
        return f"Registered for the live host (active): {listed}"

    def patient_cue(self) -> tuple[str, int | None] | None:
        """What the patient screen says now and the target to highlight
        (:func:`~myoreach_dashboard.protocol_cues.patient_instruction`), or None when nothing
        records."""
        mvc = self.mvc.cue_text()
        if mvc is not None:
            return mvc, None
        with self._lock:
            return None if self.run is None else patient_instruction(self.run.cue())

    def update(self) -> None:
        """Advance a running MVC trial or protocol by the wall time since the last call;
        refresh widgets."""
        code = self._patient_code()
        if code != self._shown_code:  # the tab names whom it calibrates
            self._shown_code = code
            self.patient_label.content = (
                f"Calibrating patient **{code}**" if code else "_No patient opened (Patients tab)._"
            )
        self.mvc.update()
        with self._lock:
            run = self.run
            if run is None:
                return
            now = time.monotonic()
            run.step(max(1e-3, (now - self._last_wall) * self._speedup))
            self._last_wall = now
            cue = run.cue()
            self.cue.content = f"## {cue.text()}"
            self.progress.value = 100.0 * run.fraction  # type: ignore[misc]
            report = run.quality()
            if report is not None:
                text = quality_summary(report)
                if self._mvc_ref is not None:  # the patient's stored MVC step
                    tail = run.tail(QUALITY_WINDOW)
                    text += "\n\n" + percent_mvc_line(percent_mvc(tail, self._mvc_ref, self._mains))
                self.quality.content = text
            elif isinstance(run, RelayProtocolRun) and run.silent:
                self.quality.content = "**No EMG from the station's sensor.**"
            if not run.done:
                return
            self._end_run()
            pid, cal = self._run_patient, self._run_mvc
        assert pid is not None
        rec = run.recording()
        try:
            path = self.records.save_protocol_recording(pid, rec, self._dir)
        except RecordError as e:
            self.recorded.content = f"**Not saved:** {e}"
            return
        with self._lock:
            self.recordings.setdefault(pid, {}).setdefault(rec.region, []).append(rec)
            self.recording_mvc.setdefault(pid, {}).setdefault(rec.region, []).append(cal)
            self._paths.setdefault(pid, {}).setdefault(rec.region, []).append(path)
        done = ", ".join(f"{r} ({len(v)})" for r, v in sorted(self.recordings[pid].items()))
        self.recorded.content = f"Saved `{path.name}`. Recorded regions: {done}"
