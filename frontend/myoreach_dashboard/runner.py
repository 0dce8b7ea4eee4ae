"""Session runner of the in-process station: start, pause, stop and emergency-stop a
training session without a live station (the one-process demonstration).

On the live station (``myoreach up``) the station's own session service runs the passes and
:class:`~myoreach_dashboard.station_runner.StationSessionRunner` only mirrors it; this
runner does the same job itself, with the same rules (the services layer stores and scores
every pass, :mod:`myoreach.services.sessions`).

One session = ``n_trials`` passes over one path in one mode. Each :meth:`SessionRunner.tick`
picks the intent (the ideal virtual patient following the path, the clinician/patient's
manual direction, or that direction through the EMG chain: the virtual patient's sEMG →
the host's pipeline → post-processed class), steps the station, records the handle, and at
the end of a pass stores it with its true status and its metrics. The EMG of every tick is
the virtual patient's (:class:`PatientEmg`) pushing in the direction it is steered (rest
when no session runs); it replaces the station's (empty) EMG in the returned state. Robot
samples are stored at seconds since the session start. The caller owns the timing (the
dashboard calls ``tick`` from one loop thread at 60 Hz); the runner itself never sleeps, so
tests drive it directly.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from myoreach import protocol as p
from myoreach.services.sessions import SCORED_COLUMNS, score_pass
from myoreach.tasks import PATH_NAMES, PathTracker, TaskPath, direction_class, get_path
from myoreach_dashboard.calibration import MAX_FORCE
from myoreach_dashboard.emg_chain import EmgChain
from myoreach_dashboard.patient_emg import PatientEmg
from myoreach_dashboard.records import PatientRecords, RecordError, RobotSampleRow
from myoreach_dashboard.station import StationState, StationView

Mode = Literal["open-loop", "closed-loop"]
IntentSource = Literal["virtual", "manual", "chain"]
RunStatus = Literal["idle", "running", "paused", "finished", "emergency_stop"]

MODES: tuple[Mode, ...] = ("open-loop", "closed-loop")
INTENT_SOURCES: tuple[IntentSource, ...] = ("virtual", "manual", "chain")
#: Columns of the storage's ``trial_metrics`` table a pass fills (the services' rule).
TRIAL_METRIC_COLUMNS: tuple[str, ...] = SCORED_COLUMNS
#: Effort of the person steering through the EMG chain [N]: the wizard's default level.
CHAIN_FORCE: float = 10.0
#: Length of the cursor trail kept for display [samples].
TRAIL_SAMPLES: int = 600


def trial_metrics(
    t: NDArray[np.float64], xy: NDArray[np.float64], path: TaskPath
) -> dict[str, float]:
    """The ``trial_metrics`` columns of a pass (times (n,) [s], handle (n, 2) [m]), by the
    services' one rule (:func:`myoreach.services.sessions.score_pass`).

    Empty when the pass cannot be scored: fewer than 3 samples, or the handle never moved
    (smoothness and SPARC undefined).
    """
    values = score_pass(t, xy, path)
    return {} if values is None else {c: values[c] for c in TRIAL_METRIC_COLUMNS}


class RunnerError(RuntimeError):
    """A command that does not fit the runner's current state (nothing was changed)."""


@dataclass(frozen=True)
class SessionPlan:
    """What to run: patient, clinician (id and user name for the audit log), mode, path name,
    number of passes, intent source; the treatment plan it is given under (``None``: none);
    the path guidance and speed (:class:`myoreach.tasks.assistance.AssistanceSettings` as a
    dict; ``None``: the plan's, else the published session's)."""

    patient_id: int
    clinician_id: int | None
    mode: Mode
    path: str
    n_trials: int = 1
    source: IntentSource = "virtual"
    actor: str = "dashboard"
    plan_id: int | None = None
    assistance: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise RunnerError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.path not in PATH_NAMES:
            raise RunnerError(f"path must be one of {', '.join(PATH_NAMES)}, got {self.path!r}")
        if not 1 <= self.n_trials <= 20:
            raise RunnerError(f"n_trials must be 1..20, got {self.n_trials}")
        if self.source not in INTENT_SOURCES:
            raise RunnerError(f"source must be one of {', '.join(INTENT_SOURCES)}")


@dataclass(frozen=True)
class TrialResult:
    """A finished pass: its index, status and metrics (empty if it could not be scored)."""

    index: int
    status: str
    metrics: dict[str, float] = field(default_factory=dict)


class SessionRunner:
    """Runs sessions on an in-process ``station`` and stores them through ``records``.

    Args:
        station: the station (in-process kinematic or MuJoCo, see :class:`StationView`).
        records: where sessions, passes and robot samples are written.
        trial_timeout: a pass that has not reached the path's end after this long stops [s].
        patient: the virtual patient whose EMG the dashboard shows and the chain classifies
            (``None``: no EMG is synthesised here and the ``chain`` source is refused).
        patient_for: the virtual stand-in of a patient id, made at each session start (the
            same person the calibration wizard recorded); ``None`` keeps ``patient``.
    """

    def __init__(
        self,
        station: StationView,
        records: PatientRecords,
        trial_timeout: float = 120.0,
        patient: PatientEmg | None = None,
        patient_for: Callable[[int], PatientEmg] | None = None,
    ) -> None:
        self.station = station
        self.records = records
        self.trial_timeout = trial_timeout
        self._lock = threading.RLock()
        self.status: RunStatus = "idle"
        self.plan: SessionPlan | None = None
        self.path: TaskPath | None = None
        self.session_id: int | None = None
        self.results: list[TrialResult] = []
        self.trail: deque[NDArray[np.float64]] = deque(maxlen=TRAIL_SAMPLES)
        self.progress = 0.0
        self.manual_intent = 0
        self.end_reason = ""
        self._tracker: PathTracker | None = None
        self._trial_index = 0
        self._clock = 0.0
        """Session time [s]: the sum of the ticks since the session started."""
        self._t: list[float] = []
        self._xy: list[NDArray[np.float64]] = []
        self._samples: list[RobotSampleRow] = []
        self.patient = patient
        self.patient_for = patient_for
        self.chain: EmgChain | None = None

    def snapshot(self) -> tuple[RunStatus, int, float]:
        """(status, number of finished passes, progress of the current pass) read together."""
        with self._lock:
            return self.status, len(self.results), self.progress

    def host_status(self) -> p.HostStatus | None:
        """The live host's status: none in-process (the chain runs here)."""
        return None

    def station_problem(self) -> str:
        """Why the station cannot run a session now (empty: it can)."""
        return ""

    # --- commands -------------------------------------------------------------------------
    def start(self, plan: SessionPlan) -> int:
        """Start a session (from idle or finished); returns the session id."""
        with self._lock:
            if self.status in ("running", "paused"):
                raise RunnerError("a session is already running; stop it first")
            if self.status == "emergency_stop" or self.station.state().safety == "emergency_stop":
                raise RunnerError("emergency stop is latched; reset the station first")
            if plan.assistance is not None:
                raise RunnerError(
                    "path guidance and adaptive assistance run on the live station "
                    "(myoreach up); this in-process station runs the published session"
                )
            local_chain = self.chain is not None and self.patient is not None
            if plan.source == "chain" and not local_chain:
                raise RunnerError("the EMG chain needs trained models (Calibration tab)")
            self.station.set_mode(plan.mode)
            if self.patient_for is not None:
                self.patient = self.patient_for(plan.patient_id)
            if self.chain is not None:
                self.chain = self.chain.fresh()
            try:
                self.session_id = self.records.start_session(
                    plan.patient_id, plan.clinician_id, plan.mode, plan.path, plan.actor,
                    passes=plan.n_trials, plan_id=plan.plan_id,
                )  # fmt: skip
            except RecordError as e:  # nothing was written: the clinician reads why
                raise RunnerError(str(e)) from e
            self.plan = plan
            self.path = get_path(plan.path)
            self.results = []
            self.end_reason = ""
            self._trial_index = 0
            self._clock = 0.0
            self.manual_intent = 0
            self._begin_trial()
            self.status = "running"
            return self.session_id

    def pause(self) -> None:
        """Hold the arm still; :meth:`resume` continues the same pass."""
        with self._lock:
            if self.status != "running":
                raise RunnerError(f"cannot pause: session is {self.status}")
            self.station.set_intent(0)
            self.station.pause(True)
            self.status = "paused"

    def resume(self) -> None:
        """Continue a paused session."""
        with self._lock:
            if self.status != "paused":
                raise RunnerError(f"cannot resume: session is {self.status}")
            self.station.pause(False)
            self.status = "running"

    def stop(self) -> None:
        """End the session now; the current pass is stored as ``stopped`` with its metrics."""
        with self._lock:
            if self.status not in ("running", "paused"):
                raise RunnerError(f"cannot stop: session is {self.status}")
            self.station.set_intent(0)
            self.station.pause(False)
            assert self.plan is not None
            self._end_trial("stopped", f"stopped by {self.plan.actor}")
            self._finish("stopped", f"stopped by {self.plan.actor}")

    def emergency_stop(self) -> None:
        """Latch the station's emergency stop first (no lock), then end a running session:
        the pass ``interrupted``, the session ``emergency_stopped``."""
        self.station.emergency_stop()
        with self._lock:
            if self.status in ("running", "paused"):
                self._end_trial("interrupted", "emergency stop")
                self._finish("emergency_stopped", "emergency stop")
            self.status = "emergency_stop"

    def reset(self) -> None:
        """Clear a latched emergency stop (the in-process station also re-centres the
        handle)."""
        with self._lock:
            if self.status in ("running", "paused"):
                raise RunnerError("cannot reset while a session runs")
            self.station.reset()
            self.trail.clear()
            self.status = "idle"

    def move_home(self) -> None:
        """Bring the handle back to the workspace centre (outside a session)."""
        with self._lock:
            if self.status in ("running", "paused"):
                raise RunnerError("cannot move the arm while a session runs")
            if self.station.state().safety == "emergency_stop":
                raise RunnerError("the emergency stop is latched: reset it first")
            self.station.reset()
            self.trail.clear()

    def set_manual_intent(self, intent: int) -> None:
        """Direction 0..8 held by the person steering (used when the source is manual)."""
        if not 0 <= intent <= 8:
            raise RunnerError(f"intent must be 0..8, got {intent}")
        self.manual_intent = intent

    # --- loop -----------------------------------------------------------------------------
    def tick(self, dt: float) -> StationState:
        """One control period of ``dt`` [s]: intent, station step, recording, trial end."""
        with self._lock:
            chunk: NDArray[np.float32] | None = None
            if self.status == "running" and self.path is not None and self._tracker:
                xy = self.station.state().handle_xy
                track = self._tracker.update(xy)
                self.progress = track.fraction
                source = self.plan.source if self.plan is not None else "virtual"
                proba: NDArray[np.float64] | None = None
                if source == "chain" and self.chain is not None:
                    chunk = self._patient_chunk(self.manual_intent, xy, dt)
                    if chunk is not None:
                        self.chain.push(chunk, xy)
                    intent, proba = self.chain.intent()
                elif source in ("manual", "chain"):
                    intent = self.manual_intent
                else:
                    intent = direction_class(track.target_xy - xy)
                if chunk is None:
                    chunk = self._patient_chunk(intent, xy, dt)
                self.station.set_intent(intent, proba)
            elif self.patient is not None:
                chunk = self._patient_chunk(0, self.station.state().handle_xy, dt)
            state = self.station.step(dt)
            if chunk is not None:
                state = replace(state, emg=chunk)
            if self.status in ("running", "paused"):
                self._clock += dt
            if self.status == "running":
                t = self._clock
                self.trail.append(state.handle_xy)
                self._t.append(t)
                self._xy.append(state.handle_xy)
                x, y = (float(v) for v in state.handle_xy)
                self._samples.append(RobotSampleRow(t, x, y, state.intent, state.safety))
                assert self._tracker is not None
                done = self._tracker.update(state.handle_xy).done
                timed_out = self._t[-1] - self._t[0] > self.trial_timeout
                if done or timed_out:
                    self._end_trial("completed" if done else "stopped",
                                    "" if done else "timeout")  # fmt: skip
                    self._next_or_finish()
            return state

    def set_chain(self, chain: EmgChain | None) -> None:
        """Classifier chain for the ``chain`` source (from the calibration wizard)."""
        with self._lock:
            self.chain = chain

    # --- internals ------------------------------------------------------------------------
    def _patient_chunk(
        self, direction: int, xy: NDArray[np.float64], dt: float
    ) -> NDArray[np.float32] | None:
        """The virtual patient's EMG of the next ``dt`` [s], pushing toward ``direction`` at
        :data:`CHAIN_FORCE` with the hand at ``xy`` [m] (None without a patient)."""
        if self.patient is None:
            return None
        self.patient.set_hand(xy)
        effort = CHAIN_FORCE / MAX_FORCE if direction else 0.0
        return self.patient.chunk_for(direction, effort, dt)

    def _begin_trial(self) -> None:
        assert self.path is not None and self.plan is not None and self.session_id is not None
        self.station.reset(self.path.start)
        self.records.begin_pass(self.session_id, self._trial_index, self.plan.path, self._clock)
        self._tracker = PathTracker(self.path)
        self._t, self._xy, self._samples = [], [], []
        self.trail.clear()
        self.progress = 0.0

    def _end_trial(self, status: str, reason: str = "") -> None:
        assert self.path is not None and self.session_id is not None and self.plan is not None
        self.records.add_robot_samples(self.session_id, self._samples)
        self._samples = []
        metrics = self.records.end_pass(
            self.session_id, self._trial_index, status, self._clock, reason,
            np.array(self._t), np.array(self._xy).reshape(-1, 2),
        )  # fmt: skip
        self.results.append(TrialResult(self._trial_index, status, metrics or {}))

    def _next_or_finish(self) -> None:
        assert self.plan is not None
        self._trial_index += 1
        if self._trial_index < self.plan.n_trials:
            self._begin_trial()
        else:
            self.station.set_intent(0)
            self._finish("completed", "")

    def _finish(self, status: str, reason: str) -> None:
        assert self.session_id is not None and self.plan is not None
        self.records.finish_session(self.session_id, status, self.plan.actor, reason=reason)
        self.end_reason = reason
        self.status = "finished"
        self._tracker = None
