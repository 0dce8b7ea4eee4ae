"""The station's session service: runs the passes of one session and ends it, once.

A :class:`SessionConductor` lives in the station recorder's process (it needs the robot
states the recorder receives, and it stores what it decides through the services layer).
From a :class:`~myoreach.protocol.SessionStart` on it

1. waits for the host to report the patient's models ready (:data:`HOST_READY_S`);
2. announces each pass (:class:`~myoreach.protocol.TrialStart` with the path's start
   point), waits for the robot to bring the handle there and report the pass
   (:data:`START_WAIT_S`), then follows the pass on the robot's states: the path tracker's
   progress, the pass's running time (pauses excluded);
3. ends the pass when the path's end is reached (``completed``), after a fixed duration
   (``completed``), after ``pass_timeout_s`` (``stopped``, reason ``timeout``), on the
   clinician's Stop (``stopped``), on an e-stop or a lost station peer (``interrupted``);
   the pass is stored with that true status and its metrics, scored once from the pass's
   robot states (:func:`myoreach.services.sessions.score_pass`) and published as a
   :class:`~myoreach.protocol.TrialResult`: the dashboard shows exactly what the
   database holds; in an adaptive session the next pass's path guidance and speed follow
   the pass's error by the assist-as-needed rule
   (:func:`myoreach.tasks.assistance.next_assistance`), stored with that pass and sent to
   the robot with its ``TrialStart``;
4. ends the session (``completed`` after the last pass, ``stopped``, ``emergency_stopped``,
   ``interrupted`` with the reason) with a :class:`~myoreach.protocol.SessionEnd`.

A lost dashboard pauses the session (the patient's screen is gone); the clinician resumes
or stops it from a dashboard that comes back, or from the API. :meth:`SessionConductor.
state` is what the station publishes as :class:`~myoreach.protocol.SessionState`.

Times are seconds since the session start (the ``t_mono`` of its ``session_start``), on the
monotonic clock every process of the station shares.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final, Literal, Protocol

import msgspec

from myoreach import protocol as p
from myoreach.services.sessions import PassOutcome
from myoreach.tasks import PathTracker, TaskPath, get_path
from myoreach.tasks.assistance import (
    AssistanceSettings,
    PassAssistance,
    assistance_from,
    next_assistance,
)

#: Longest wait for the host to load the session's patient models [s].
HOST_READY_S: Final[float] = 60.0
#: Longest wait for the robot to bring the handle to a pass's start [s].
START_WAIT_S: Final[float] = 30.0
#: After an e-stop, the session ends once the robot reports the latched stop (so the
#: recording shows it), or after this long at the latest [s].
ESTOP_CONFIRM_S: Final[float] = 0.5
#: Station roles whose loss interrupts a running session.
STATION_ROLES: Final[frozenset[str]] = frozenset({"sensor", "host", "robot"})

Phase = Literal["waiting_host", "starting", "running", "ended"]


class PassStore(Protocol):
    """Where the conductor stores what it decides (the services layer, off the loop)."""

    async def begin_pass(
        self,
        session_id: int,
        index: int,
        path: str,
        t_start: float,
        assistance: PassAssistance,
        note: str,
    ) -> None:
        """Store pass ``index`` as running from session time ``t_start`` [s], with its
        ``assistance`` and why it changed (``note``)."""
        ...

    async def end_pass(
        self,
        session_id: int,
        index: int,
        status: str,
        t_end: float,
        reason: str,
        trajectory: tuple[list[float], list[tuple[float, float]]],
    ) -> PassOutcome:
        """Store the pass's true status and its metrics scored from ``trajectory`` (times
        [s], handle positions [m])."""
        ...

    async def finish(self, session_id: int, status: str, reason: str) -> None:
        """End the session (once) with ``status`` and ``reason``."""
        ...


@dataclass
class _Pass:
    index: int
    tracker: PathTracker
    started_wait: float
    t_start: float = 0.0
    running: bool = False
    run_time: float = 0.0
    last_t: float | None = None
    times: list[float] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)


class SessionConductor:
    """Runs the session ``plan`` (see the module docstring).

    Args:
        plan: the session's start message (its ``t_mono`` is the session's time 0).
        store: where passes and the session's end are stored.
        publish: sends a message to the station (the recorder's peer).
        host_alive: whether a host is connected now.
        clock: the monotonic clock [s] (tests may pass their own).
    """

    def __init__(
        self,
        plan: p.SessionStart,
        store: PassStore,
        publish: Callable[[p.Message], None],
        host_alive: Callable[[], bool],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.plan = plan
        self.session_id = plan.session_id
        self.t0 = plan.t_mono
        self._store = store
        self._publish = publish
        self._host_alive = host_alive
        self._clock = clock
        self.path: TaskPath = get_path(plan.path)
        self.phase: Phase = "waiting_host"
        self.status: p.SessionStatus = "running"
        self.reason = ""
        self.paused = False
        self.completed = 0
        self.trial_status = "waiting for the classifier"
        self._pass: _Pass | None = None
        self._ending = False
        self._estop: tuple[float, str, float] | None = None
        """A pending e-stop: (session time [s], reason, clock deadline [s])."""
        self._wait_until = clock() + HOST_READY_S
        self.results: list[PassOutcome] = []
        self.settings: AssistanceSettings = assistance_from(msgspec.structs.asdict(plan.assistance))
        self.assistance: PassAssistance = self.settings.first
        """The settings of the current (or last) pass."""
        self.assistance_note = ""
        """Why :attr:`assistance` changed from the previous pass (empty: it did not)."""

    # ------------------------------------------------------------ read-outs

    @property
    def active(self) -> bool:
        """The session has not ended."""
        return self.phase != "ended"

    @property
    def trial(self) -> int:
        """Index of the current (or last) pass, -1 before the first."""
        return -1 if self._pass is None else self._pass.index

    @property
    def progress(self) -> float:
        """Fraction of the current pass done, in [0, 1]."""
        run = self._pass
        if run is None or not run.running:
            return 0.0
        if self.plan.pass_duration_s > 0:
            return min(1.0, run.run_time / self.plan.pass_duration_s)
        return float(min(1.0, max(0.0, run.tracker.state().fraction)))

    def session_time(self, t_mono: float) -> float:
        """Session time [s] of a monotonic time [s] (never negative)."""
        return max(0.0, t_mono - self.t0)

    def state(self) -> p.SessionState:
        """The session's state as the station publishes it."""
        plan = self.plan
        trial_status = "paused" if self.paused and self.active else self.trial_status
        return p.SessionState(
            session_id=self.session_id, status=self.status, patient_id=plan.patient_id,
            mode=plan.mode, path=plan.path, passes=plan.passes, trial=self.trial,
            trial_status=trial_status[:64], progress=self.progress, completed=self.completed,
            reason=self.reason[:2000], adaptive=self.settings.adaptive,
            guidance=self.assistance.guidance, speed=self.assistance.speed,
            assistance_note=self.assistance_note[:2000],
        )  # fmt: skip

    # ------------------------------------------------------------ inputs

    async def start(self) -> None:
        """The session begins: wait for the host's models (a host that is not connected yet,
        e.g. restarting, has :data:`HOST_READY_S` to join and load them)."""
        if not self._host_alive():
            self.trial_status = "waiting for the classifier to connect"

    def on_peer_joined(self, role: str) -> None:
        """A host that joins while the session waits for one is told of the session."""
        if role == "host" and self.phase == "waiting_host" and self.active:
            self._publish(msgspec.structs.replace(self.plan))  # a copy: the plan keeps time 0

    async def on_host_status(self, msg: p.HostStatus) -> None:
        """The host's models for this session: ready starts the first pass."""
        if msg.session_id != self.session_id or self.phase != "waiting_host":
            return
        if msg.state == "error":
            await self._end_session("interrupted", f"the classifier cannot run: {msg.message}")
        elif msg.state == "ready":
            await self._start_pass(0)

    async def on_refused(self, msg: p.CommandRefused) -> None:
        """A station process refused a command of this session: it cannot go on."""
        if msg.session_id != self.session_id or not self.active:
            return
        if msg.command in ("session_start", "mode", "trial_start"):
            await self._end_session("interrupted", f"{msg.command} refused: {msg.reason}")

    async def on_robot_state(self, msg: p.RobotState) -> None:
        """Follow the pass on the robot's state; end it (or the session) when due."""
        if not self.active:
            return
        if msg.estopped:
            t_stop, why, _ = self._estop or (None, "emergency stop", 0.0)
            await self._end_session("emergency_stopped", why, t_stop)
            return
        if self._estop is not None:
            return  # the pass ended at the e-stop; waiting for the robot to confirm it
        if msg.protective_stop:
            await self._end_session("interrupted", "protective stop (force limit)")
            return
        if msg.held and msg.session_id == self.session_id:  # not a hold of an earlier one
            await self._end_session("interrupted", msg.held)
            return
        run = self._pass
        if run is None or self.phase not in ("starting", "running"):
            return
        t = self.session_time(msg.t_state if msg.t_state > 0 else msg.t_mono)
        if self.phase == "starting":
            if msg.trial != run.index:
                return
            self.phase = "running"
            run.running = True
            run.t_start = t
            self.trial_status = "running"
        if msg.trial != run.index:
            return  # a state published before the robot took the pass
        if run.last_t is not None and not msg.paused:
            run.run_time += max(0.0, t - run.last_t)
        run.last_t = t
        if run.times and t <= run.times[-1]:
            return
        run.times.append(t)
        run.xy.append((msg.x, msg.y))
        done = run.tracker.update((msg.x, msg.y)).done
        plan = self.plan
        if plan.pass_duration_s > 0:
            if run.run_time >= plan.pass_duration_s:
                await self._end_pass("completed", "", t)
        elif done:
            await self._end_pass("completed", "", t)
        elif run.run_time >= plan.pass_timeout_s:
            await self._end_pass("stopped", "timeout", t)

    async def on_stop(self, by: str, t_mono: float) -> None:
        """The clinician's Stop: the pass ends ``stopped``, then the session."""
        if not self.active:
            return
        reason = f"stopped by {by}" if by else "stopped"
        await self._end_session("stopped", reason, self.session_time(t_mono))

    async def on_estop(self, reason: str, t_mono: float) -> None:
        """An emergency stop: the pass is interrupted at its time, the session ends
        emergency-stopped once the robot reports the stop (at most :data:`ESTOP_CONFIRM_S`
        later)."""
        if self.active and self._estop is None:
            self._estop = (self.session_time(t_mono), reason or "emergency stop",
                           self._clock() + ESTOP_CONFIRM_S)  # fmt: skip

    def on_pause(self, paused: bool, reason: str = "") -> None:
        """Pause or resume (the pass's clock stops while the robot reports it paused)."""
        if not self.active:
            return
        self.paused = paused
        if paused:
            self.reason = reason
        elif self.reason and self.status == "running":
            self.reason = ""

    async def on_peer_lost(self, role: str, name: str, t_mono: float) -> None:
        """A station peer was lost: the host, robot or sensor interrupts the session; the
        dashboard pauses it (its patient screen is gone)."""
        if not self.active:
            return
        if role in STATION_ROLES:
            await self._end_session(
                "interrupted", f"the {role} ({name}) was lost", self.session_time(t_mono)
            )
        elif role == "dashboard" and not self.paused:
            why = "the dashboard was lost: resume or stop the session when it is back"
            self.on_pause(True, why)
            self._publish(p.Pause(session_id=self.session_id, reason=why))

    async def abort(self, reason: str) -> None:
        """End the session now as ``interrupted`` (the station is shutting down)."""
        await self._end_session("interrupted", reason)

    async def tick(self) -> None:
        """Check the waits (the host's models, the robot reaching a pass's start, the robot
        confirming an e-stop)."""
        if self.active and self._estop is not None and self._clock() >= self._estop[2]:
            await self._end_session("emergency_stopped", self._estop[1], self._estop[0])
            return
        if not self.active or self._estop is not None or self._clock() < self._wait_until:
            return
        if self.phase == "waiting_host":
            await self._end_session(
                "interrupted", f"the classifier was not ready within {HOST_READY_S:g} s"
            )
        elif self.phase == "starting":
            await self._end_session(
                "interrupted", f"the robot did not reach the pass's start in {START_WAIT_S:g} s"
            )

    # ------------------------------------------------------------ decisions

    async def _start_pass(self, index: int) -> None:
        start = self.path.start
        self._pass = _Pass(index, PathTracker(self.path), started_wait=self._clock())
        self.phase = "starting"
        self.trial_status = "moving to the start"
        self._wait_until = self._clock() + START_WAIT_S
        t = self.session_time(self._clock())
        level, note = self.assistance, self.assistance_note
        await self._store.begin_pass(self.session_id, index, self.plan.path, t, level, note)
        self._publish(p.TrialStart(session_id=self.session_id, index=index, path=self.plan.path,
                                   start_x=float(start[0]), start_y=float(start[1]),
                                   guidance=level.guidance, speed=level.speed,
                                   note=note))  # fmt: skip

    async def _end_pass(self, status: p.TrialStatus, reason: str, t: float) -> None:
        run = self._pass
        assert run is not None
        self.phase = "starting"  # no more states for this pass while it is stored
        self._publish(p.TrialEnd(session_id=self.session_id, index=run.index, status=status,
                                 reason=reason[:2000]))  # fmt: skip
        outcome = await self._store.end_pass(
            self.session_id, run.index, status, t, reason, (run.times, run.xy)
        )
        self.results.append(outcome)
        self.completed += 1
        self.trial_status = status
        self._publish(p.TrialResult(session_id=self.session_id, trial=run.index, status=status,
                                    metrics=dict(outcome.metrics or {})))  # fmt: skip
        if run.index + 1 < self.plan.passes:
            self._adapt(outcome, reason)
            await self._start_pass(run.index + 1)
        else:
            await self._end_session("completed", "", t)

    def _adapt(self, outcome: PassOutcome, reason: str) -> None:
        """The next pass's assistance after a pass that ended ``completed`` or timed out
        (unchanged after any other end, and when the session is not adaptive)."""
        completed = outcome.status == "completed"
        if not self.settings.adaptive or not (completed or reason == "timeout"):
            self.assistance_note = ""
            return
        rms = (outcome.metrics or {}).get("rms_distance")
        change = next_assistance(
            self.settings,
            self.assistance,
            completed=completed,
            rms_error_mm=None if rms is None else 1000.0 * float(rms),
        )
        self.assistance, self.assistance_note = change.level, change.note

    async def _end_session(
        self, status: p.SessionStatus, reason: str, t: float | None = None
    ) -> None:
        if not self.active or self._ending:
            return
        self._ending = True
        run = self._pass
        open_pass = run is not None and self.phase in ("starting", "running") and (
            not self.results or self.results[-1].index != run.index
        )
        self.phase = "ended"
        self.status = status
        self.reason = reason
        t_end = self.session_time(self._clock()) if t is None else t
        if open_pass and run is not None:
            pass_status: p.TrialStatus = "stopped" if status == "stopped" else "interrupted"
            self._publish(p.TrialEnd(session_id=self.session_id, index=run.index,
                                     status=pass_status, reason=reason[:2000]))  # fmt: skip
            outcome = await self._store.end_pass(
                self.session_id, run.index, pass_status, t_end, reason, (run.times, run.xy)
            )
            self.results.append(outcome)
            self.completed += 1
            self.trial_status = pass_status
            self._publish(p.TrialResult(session_id=self.session_id, trial=run.index,
                                        status=pass_status,
                                        metrics=dict(outcome.metrics or {})))  # fmt: skip
        await self._store.finish(self.session_id, status, reason)
        self._publish(p.SessionEnd(session_id=self.session_id, status=status,
                                   reason=reason[:2000]))  # fmt: skip
