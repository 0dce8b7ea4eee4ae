"""The dashboard's session controls on the live station: a mirror of the station's session.

On ``myoreach up`` the station's own session service (in the recorder process) runs the
passes, ends them, stores them and ends the session; :class:`StationSessionRunner` plans the
session in the database, asks the station to run it through the dashboard's
:class:`~myoreach_dashboard.relay_station.RelayStation`, and from then on shows what the
station says: its :class:`~myoreach.protocol.SessionState` (status, pass, progress,
pause and why) and the stored pass results (the metrics exactly as the database holds them).

It has the interface of the in-process :class:`~myoreach_dashboard.runner.SessionRunner`, so
the session tab drives either. The emergency stop never waits: it is handed to the relay
link first, then the runner notes it. A dashboard that restarts mid-session finds the
station's running session in its state messages and takes it over (shown paused: the
station pauses a session when its dashboard is lost).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Final

import numpy as np
from numpy.typing import NDArray

from myoreach import protocol as p
from myoreach.tasks import TaskPath, get_path
from myoreach_dashboard.records import PatientRecords, RecordError
from myoreach_dashboard.relay_station import RelayStation, RelayStationError
from myoreach_dashboard.runner import (
    TRAIL_SAMPLES,
    RunnerError,
    RunStatus,
    SessionPlan,
    TrialResult,
)
from myoreach_dashboard.station import StationState

#: Longest wait for the station's session service to accept a start [s].
ACCEPT_WAIT_S: Final[float] = 5.0


class StationSessionRunner:
    """Session controls of the dashboard on the live station (see the module docstring).

    Args:
        station: the dashboard's relay station.
        records: where sessions are planned (the station stores everything else).
        trial_timeout: a pass that has not reached the path's end after this long of
            running time ends ``stopped`` [s] (the station's session service applies it).
    """

    def __init__(
        self, station: RelayStation, records: PatientRecords, trial_timeout: float = 120.0
    ) -> None:
        self.station = station
        self.records = records
        self.trial_timeout = trial_timeout
        self._lock = threading.Lock()
        self.status: RunStatus = "idle"
        self.plan: SessionPlan | None = None
        self.path: TaskPath | None = None
        self.session_id: int | None = None
        self.results: list[TrialResult] = []
        self.trail: deque[NDArray[np.float64]] = deque(maxlen=TRAIL_SAMPLES)
        self.progress = 0.0
        self.manual_intent = 0
        self.end_reason = ""
        self.pause_reason = ""
        self.trial = -1
        self.trial_status = ""
        self.adaptive = False
        self.assistance: dict[int, tuple[float, float, str]] = {}
        """Pass index → (path guidance, speed factor, why they changed) as the station's
        session service set them (the passes seen running)."""
        self.chain = None
        self.relay_errors: deque[str] = deque(maxlen=20)
        self._estopped = False

    def snapshot(self) -> tuple[RunStatus, int, float]:
        """(status, number of finished passes, progress of the current pass) read together."""
        with self._lock:
            return self.status, len(self.results), self.progress

    def host_status(self) -> p.HostStatus | None:
        """The host's latest status for this session (its patient's models loading, ready,
        or the error that keeps it from classifying); ``None`` before it reported."""
        got = self.station.host_status()
        if got is None or self.session_id is None or got[0] != self.session_id:
            return None
        return got[1]

    def gaps(self) -> list[p.DataGap]:
        """The data gaps the station stored for this session (EMG that went missing)."""
        if self.session_id is None:
            return []
        return [g for g in self.station.gaps if g.session_id == self.session_id]

    def station_problem(self) -> str:
        """Why the station cannot run a session now (empty: it can): its link is down or a
        station process is missing."""
        if not self.station.connected:
            return "the dashboard's link to the station is down (reconnecting)"
        missing = self.station.missing_roles()
        return f"station processes missing: {', '.join(missing)}" if missing else ""

    # --- commands -------------------------------------------------------------------------
    def start(self, plan: SessionPlan) -> int:
        """Plan the session and ask the station to run it; returns once the station took it.

        Raises:
            RunnerError: a session runs, a stop is latched, the station is incomplete or
                refused it (the planned session is then closed ``interrupted``).
        """
        with self._lock:
            if self.status in ("running", "paused"):
                raise RunnerError("a session is already running; stop it first")
            if self._estopped or self.station.state().safety == "emergency_stop":
                raise RunnerError("emergency stop is latched; reset the station first")
        problem = self.station_problem()
        if problem:
            raise RunnerError(f"the station cannot run a session: {problem}")
        try:
            sid = self.records.plan_session(
                plan.patient_id, plan.clinician_id, plan.mode, plan.path, plan.actor,
                passes=plan.n_trials, plan_id=plan.plan_id, assistance=plan.assistance,
            )  # fmt: skip
        except RecordError as e:
            raise RunnerError(str(e)) from e
        refusals_before = len(self.station.refusals)
        try:
            if plan.source == "virtual":
                self.station.release_manual()  # the station's patient follows its own path
            self.station.session_id = sid
            self.station.start_session(
                sid, plan.patient_id, plan.mode, plan.path, plan.n_trials, plan.actor,
                pass_timeout_s=min(3600.0, max(1.0, self.trial_timeout)),
            )  # fmt: skip
        except RelayStationError as e:
            self._give_up(sid, plan, f"the station did not get the session: {e}")
        deadline = time.monotonic() + ACCEPT_WAIT_S
        while True:  # no lock held: the e-stop and the refresh go on meanwhile
            state = self.station.session_state()
            if state is not None and state.session_id == sid:
                break
            refused = self.station.refusal_for(sid, refusals_before)
            if refused is not None:
                self._give_up(sid, plan, f"the station refused the session: {refused.reason}")
            if time.monotonic() > deadline:
                self._give_up(sid, plan, "the station's session service did not answer "
                              f"within {ACCEPT_WAIT_S:g} s (is the recorder running?)")  # fmt: skip
            time.sleep(0.02)
        with self._lock:
            self._adopt(sid, plan)
        return sid

    def _give_up(self, sid: int, plan: SessionPlan, why: str) -> None:
        self.records.finish_session(sid, "interrupted", plan.actor, reason=why[:255])
        raise RunnerError(why)

    def _adopt(self, sid: int, plan: SessionPlan) -> None:
        self.session_id = sid
        self.station.session_id = sid
        self.plan = plan
        self.path = get_path(plan.path)
        self.results = []
        self.assistance = {}
        self.adaptive = False
        self.trail.clear()
        self.progress = 0.0
        self.end_reason = ""
        self.manual_intent = 0
        self.status = "emergency_stop" if self._estopped else "running"

    def pause(self) -> None:
        """Hold the arm still (the pass's clock stops); :meth:`resume` continues."""
        if self.status != "running":
            raise RunnerError(f"cannot pause: session is {self.status}")
        if self._steering():
            self.station.set_intent(0)
        self.station.pause(True)

    def resume(self) -> None:
        """Continue a paused session (also one the station paused for a lost dashboard)."""
        if self.status != "paused":
            raise RunnerError(f"cannot resume: session is {self.status}")
        self.station.pause(False)

    def stop(self) -> None:
        """Ask the station to stop: the pass is stored ``stopped``, then the session."""
        if self.status not in ("running", "paused") or self.session_id is None:
            raise RunnerError(f"cannot stop: session is {self.status}")
        actor = self.plan.actor if self.plan is not None else "dashboard"
        self.station.stop_session(self.session_id, actor)
        # the Stop is the clinician's action: audited here; the station ends the session
        self.records.audit(actor, "session_stop", f"session/{self.session_id}")

    def emergency_stop(self) -> None:
        """Latch the station's emergency stop: handed to the relay link first (no lock, no
        network wait); the station ends the running pass and the session."""
        try:
            self.station.emergency_stop()
        except RelayStationError as e:  # the link thread is gone: say so loudly
            self.relay_errors.append(f"emergency stop not sent: {e}")
            raise RunnerError(f"the emergency stop could not be sent: {e}") from e
        self._estopped = True
        self.status = "emergency_stop"
        if self.session_id is not None:
            actor = self.plan.actor if self.plan is not None else "dashboard"
            self.records.audit(actor, "session_emergency_stop", f"session/{self.session_id}")

    def reset(self) -> None:
        """Clear the latched emergency stop (the arm stays where it is, at rest)."""
        if self.status in ("running", "paused"):
            raise RunnerError("cannot reset while a session runs")
        self.station.reset_estop()
        self._estopped = False
        self.trail.clear()
        self.status = "idle" if self.session_id is None else "finished"

    def move_home(self) -> None:
        """Bring the handle back to the workspace centre (a deliberate, separate motion)."""
        if self.status in ("running", "paused"):
            raise RunnerError("cannot move the arm while a session runs")
        if self._estopped or self.station.state().safety == "emergency_stop":
            raise RunnerError("the emergency stop is latched: reset it first")
        self.station.move_to(None)

    def set_manual_intent(self, intent: int) -> None:
        """Direction 0..8 held by the person steering (manual and chain sources)."""
        if not 0 <= intent <= 8:
            raise RunnerError(f"intent must be 0..8, got {intent}")
        self.manual_intent = intent

    def set_chain(self, chain: object) -> None:
        """No in-process chain on the live station (the host classifies)."""

    def _steering(self) -> bool:
        return self.plan is not None and self.plan.source != "virtual"

    # --- loop -----------------------------------------------------------------------------
    def tick(self, dt: float) -> StationState:
        """Mirror the station's session; steer the patient when a person does; return the
        latest station state."""
        state = self.station.step(dt)
        session = self.station.session_state()
        with self._lock:
            self._follow(session, state)
        if self.status == "running" and self._steering():
            try:
                self.station.set_intent(self.manual_intent)
            except RelayStationError as e:
                self.relay_errors.append(str(e))
        return state

    def _follow(self, session: p.SessionState | None, state: StationState) -> None:
        """Take the station's word for the session's status, pass and results (lock held)."""
        if session is None:
            return
        if self.session_id is None or session.session_id != self.session_id:
            if session.status == "running" and session.session_id >= 0:
                self._take_over(session)  # this dashboard restarted mid-session
            else:
                return
        self.trial = session.trial
        self.trial_status = session.trial_status
        self.adaptive = session.adaptive
        if session.trial >= 0:
            self.assistance[session.trial] = (session.guidance, session.speed,
                                              session.assistance_note)  # fmt: skip
        self.progress = session.progress
        self.pause_reason = session.reason if session.trial_status == "paused" else ""
        self.results = [
            TrialResult(r.trial, r.status, dict(r.metrics))
            for r in self.station.results(session.session_id)
        ]
        if session.status == "running":
            if not self._estopped:
                self.status = "paused" if session.trial_status == "paused" else "running"
            if session.trial_status == "running":
                self.trail.append(state.handle_xy)
            elif session.trial_status.startswith("moving"):
                self.trail.clear()
        else:
            self.end_reason = session.reason
            self.status = "emergency_stop" if self._estopped else "finished"

    def _take_over(self, session: p.SessionState) -> None:
        plan = SessionPlan(
            patient_id=session.patient_id if session.patient_id is not None else 0,
            clinician_id=None, mode=session.mode, path=session.path,
            n_trials=max(1, session.passes), actor="dashboard",
        )  # fmt: skip
        self._adopt(session.session_id, plan)
