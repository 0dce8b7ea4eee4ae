"""The robot process: a :class:`myoreach_sim.station.RobotStation` behind a relay peer.

The station runs in real time on the monotonic clock: every ``tick_s`` the commands and
intents received since the last tick are handed to the station and it is stepped (500 Hz
control) up to now, in a worker thread so the event loop keeps serving heartbeats. A tick
catches up at most :data:`MAX_CATCH_UP_S` of simulated time; a process that did not get the
CPU for longer skips the rest instead of replaying it (``overruns``). The
station's clock never restarts while the process runs, so the state's ``t_state`` (the
monotonic time a state refers to) is one time base with every other process's. An
intent's age counts from the EMG it was computed from: the older of its ``t_mono`` (when
the host produced it) and its ``emg_sent`` stamp (when the sensor sent the chunk) becomes
its station stamp, so the station's own deadline turns into rest an intent that arrives
late, and one that a host falling behind computed from EMG older than the deadline. The
state is published on ``robot.state`` at ``state_hz``.

The arm follows intents only while a pass runs: between :class:`~myoreach.protocol.
TrialStart` (once the handle has been brought to the pass's start, the state's ``trial``
names the pass) and :class:`~myoreach.protocol.TrialEnd` (or the session's end or
stop). Outside a pass it rests, whatever the classifier says.

Every safety rule lives here, after the controller:

- ``estop`` latches the emergency stop; a force above the limit latches the protective
  stop. Only :class:`~myoreach.protocol.EstopReset` clears them, and it moves nothing
  (ISO 13850: resetting is its own action, and starting is another). While a stop is
  latched, a session start, a pass start and a move are refused
  (:class:`~myoreach.protocol.CommandRefused`).
- A lost host (its ``presence`` notice, or the relay link itself going down) is rest at
  once. During a session, losing the host, the station recorder or the relay link *holds*
  the arm at rest (``held`` in the state, intents ignored, the joints stopped so that a
  hand still pushing does not move it either) until the next session start, or a move
  after the session: that session is interrupted (the recorder closes it).
- :class:`~myoreach.protocol.Pause` holds the arm at rest until ``Resume``.
- A pass's path guidance and speed factor (assist-as-needed,
  :mod:`myoreach.tasks.assistance`) outside their ranges refuse the pass; the guidance acts
  only while the pass runs (toward the path's nearest point, its force capped), and the
  paper's settings (no guidance, speed 1) return when it ends.
- :class:`~myoreach.protocol.MoveTo` brings the handle to a point at the station's
  homing speed (refused while a stop is latched or a pass runs).

A :class:`~myoreach.protocol.SessionStart` switches the station to the session's mode
once the arm is at rest (it waits up to :data:`MODE_WAIT_S` for the arm to settle, then
refuses with ``command = "mode"``).
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.tasks import PathTracker, get_path
from myoreach_sim.controller import Mode
from myoreach_sim.station import MOVE_TOLERANCE, InvalidCommandError, RobotStation

SUBSCRIPTIONS: tuple[str, ...] = ("intent", "estop", "presence", "session.event")
#: Name of the station's recorder peer (its loss during a session holds the arm).
STATION_RECORDER_NAME: Final[str] = "station-recorder"
#: Why a session start (or a pass, or a move) is refused while a stop is latched.
START_REFUSED: Final[str] = (
    "the robot's emergency or protective stop is latched: reset it before starting a session"
)
#: Longest wait for the arm to come to rest before a session's mode switch is refused [s].
MODE_WAIT_S: Final[float] = 3.0

#: The most simulated time one control tick catches up [s]. A short scheduling hiccup is
#: replayed, so the simulated arm keeps real time (a stop takes the time it takes); a robot
#: process that did not get the CPU for longer (a busy machine, a frozen process) does not
#: replay the missed time in one burst, which would starve its own event loop (late states,
#: late intents, a growing backlog): the station's clock skips the rest
#: (:meth:`~myoreach_sim.station.RobotStation.skip_to`), counted in ``overruns``.
MAX_CATCH_UP_S: Final[float] = 0.2

#: A command the worker thread applies to the station: ``(done, reply)``; not done = try
#: again next tick (and keep the commands after it waiting).
_Command = Callable[[RobotStation], tuple[bool, p.Message | None]]


@dataclass
class RobotCounters:
    """What the robot did with what it received."""

    intents_received: int = 0
    intents_applied: int = 0
    intents_stale: int = 0
    intents_invalid: int = 0
    intents_outside_pass: int = 0
    host_lost: int = 0
    holds: int = 0
    states_published: int = 0
    overruns: int = 0
    """Control ticks that found the simulation more than :data:`MAX_CATCH_UP_S` behind."""
    skipped_s: float = 0.0
    """Simulated time skipped by those ticks [s]."""
    emg_age_max_ms: float = 0.0
    """Oldest EMG an applied intent was computed from, on the station's clock when the
    controller took it [ms] (at most the intent deadline)."""
    latency_ms: list[float] = field(default_factory=list)
    """Per applied intent: EMG chunk sent by the sensor -> intent handed to the controller
    (wall clock [ms])."""

    def summary(self) -> dict[str, Any]:
        """JSON-able counters with latency percentiles instead of the raw list."""
        out: dict[str, Any] = {k: v for k, v in asdict(self).items() if k != "latency_ms"}
        lat = np.asarray(self.latency_ms)
        out["latency_ms"] = {
            "n": int(lat.size),
            "p50": float(np.percentile(lat, 50)) if lat.size else None,
            "p99": float(np.percentile(lat, 99)) if lat.size else None,
            "max": float(lat.max()) if lat.size else None,
        }
        return out


@dataclass
class _Pass:
    """The pass the robot runs (or moves to the start of)."""

    session_id: int
    index: int
    hand: PathTracker | None
    start: tuple[float, float]
    started: bool = False


class RobotService:
    """Runs ``station`` for ``peer`` (role ``robot``, subscribed to :data:`SUBSCRIPTIONS`).

    Args:
        peer: the robot's relay peer.
        station: the simulated station.
        state_hz: robot state publication rate [Hz].
        tick_s: control catch-up period [s].
    """

    def __init__(
        self, peer: Peer, station: RobotStation, state_hz: float = 60.0, tick_s: float = 0.005
    ) -> None:
        self.peer = peer
        self.station = station
        self.state_hz = state_hz
        self.tick_s = tick_s
        self.counters = RobotCounters()
        self._t0 = time.monotonic() - station.t
        self._pending: list[tuple[int, float, float, int, float]] = []
        """Intents received since the last tick: (class, t_mono [s], intensity, seq, the
        sensor's stamp of their EMG [s, monotonic])."""
        self._commands: deque[_Command] = deque()
        self._urgent: deque[_Command] = deque()
        """Commands applied before any other, never kept waiting (e-stop, hold)."""
        self._link_up = False
        self._rest_now = False
        self._paused = False
        self.session_id = -1
        self.held = ""
        self._pass: _Pass | None = None
        self.last_intent_seq = -1

    def station_time(self, t_mono: float) -> float:
        """Station clock [s] of a monotonic time [s]."""
        return t_mono - self._t0

    @property
    def trial(self) -> int:
        """Index of the pass being run (-1: none, or the handle is still moving to its start)."""
        run = self._pass
        return run.index if run is not None and run.started else -1

    async def run(self) -> None:
        """Serve until cancelled (a task group owns the inbox and control loops)."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._inbox())
            tg.create_task(self._control())

    # ------------------------------------------------------------ inbox (event loop)

    async def _inbox(self) -> None:
        deadline = self.station.config.safety.intent_deadline
        c = self.counters
        while True:
            msg = await self.peer.recv()
            if isinstance(msg, p.Intent):
                c.intents_received += 1
                sent = msg.stamps.get("emg_sent", msg.t_mono)
                born = min(msg.t_mono, sent)  # the older of the EMG and the decision
                if time.monotonic() - born > deadline:
                    c.intents_stale += 1
                self._pending.append((msg.cls, born, msg.intensity, msg.seq, sent))
            elif isinstance(msg, p.Estop):
                self._estop()
            elif isinstance(msg, p.PeerStatus) and not msg.alive:
                self._peer_lost(msg)
            else:
                self._session_message(msg)

    def _estop(self) -> None:
        """Latch the e-stop at the next tick, ahead of every other waiting command."""

        def latch(st: RobotStation) -> tuple[bool, p.Message | None]:
            st.estop()
            self._pass = None
            return True, None

        self._urgent.append(latch)

    def _peer_lost(self, msg: p.PeerStatus) -> None:
        if msg.role == "host" and not self.peer.alive("host"):
            self.counters.host_lost += 1
            self._rest_now = True
            self._hold("the host (classifier) was lost")
        elif msg.role == "recorder" and msg.name == STATION_RECORDER_NAME:
            self._hold("the station recorder was lost")

    def _hold(self, reason: str) -> None:
        """During a session: rest and ignore intents until the next session start."""
        self._rest_now = True

        def hold(st: RobotStation) -> tuple[bool, p.Message | None]:
            if self.session_id >= 0 and not self.held:
                self.held = reason
                self.counters.holds += 1
                _stop_pass(self, st)
            return True, None

        self._urgent.append(hold)

    def _session_message(self, msg: p.Message) -> None:
        cmd: _Command | None = None
        if isinstance(msg, p.SessionStart):
            cmd = self._start_command(msg)
        elif isinstance(msg, p.TrialStart):
            cmd = self._trial_command(msg)
        elif isinstance(msg, p.TrialEnd | p.SessionStop | p.SessionEnd):
            cmd = self._end_command(msg)
            self._rest_now = True
        elif isinstance(msg, p.Pause | p.Resume):
            paused = isinstance(msg, p.Pause)

            def pause(st: RobotStation) -> tuple[bool, p.Message | None]:
                self._paused = paused
                return True, None

            cmd = pause
        elif isinstance(msg, p.EstopReset):
            cmd = _rearm
        elif isinstance(msg, p.MoveTo):
            cmd = self._move_command(msg)
        if cmd is not None:
            self._commands.append(cmd)

    # ------------------------------------------------------------ commands (worker thread)

    def _start_command(self, msg: p.SessionStart) -> _Command:
        deadline = time.monotonic() + MODE_WAIT_S

        def start(st: RobotStation) -> tuple[bool, p.Message | None]:
            if st.estopped or st.protective_stop:
                return True, p.CommandRefused(
                    session_id=msg.session_id, command="session_start", reason=START_REFUSED
                )
            try:
                st.set_mode(msg.mode)
            except InvalidCommandError as exc:
                if time.monotonic() < deadline:
                    return False, None  # the arm is still settling: try again next tick
                return True, p.CommandRefused(
                    session_id=msg.session_id, command="mode", reason=str(exc)
                )
            self.session_id = msg.session_id
            self.held = ""
            self._paused = False
            self._pass = None
            return True, None

        return start

    def _trial_command(self, msg: p.TrialStart) -> _Command:
        def trial(st: RobotStation) -> tuple[bool, p.Message | None]:
            if msg.session_id != self.session_id:
                return True, None  # the session ended meanwhile
            refused = START_REFUSED if st.estopped or st.protective_stop else self.held
            if refused:
                return True, p.CommandRefused(
                    session_id=msg.session_id, command="trial_start", reason=refused
                )
            try:
                st.set_assistance(msg.guidance, msg.speed)
                st.move_to((msg.start_x, msg.start_y))
            except InvalidCommandError as exc:
                st.set_assistance(0.0, 1.0)
                return True, p.CommandRefused(
                    session_id=msg.session_id, command="trial_start", reason=str(exc)
                )
            try:
                hand = PathTracker(get_path(msg.path))
            except ValueError:
                hand = None
            self._pass = _Pass(msg.session_id, msg.index, hand, (msg.start_x, msg.start_y))
            return True, None

        return trial

    def _end_command(self, msg: p.TrialEnd | p.SessionStop | p.SessionEnd) -> _Command:
        def end(st: RobotStation) -> tuple[bool, p.Message | None]:
            if msg.session_id != self.session_id:
                return True, None
            run = self._pass
            if not isinstance(msg, p.TrialEnd) or (run is not None and run.index == msg.index):
                _stop_pass(self, st)  # a stop rests at once; the recorder's ends follow
            if not isinstance(msg, p.SessionEnd):
                return True, None
            self.session_id = -1  # a hold stays until the next session start or move
            self._paused = False
            stats = p.PeerStats(
                session_id=msg.session_id, role="robot", counters=self.counters.summary()
            )
            return True, stats

        return end

    def _move_command(self, msg: p.MoveTo) -> _Command:
        def move(st: RobotStation) -> tuple[bool, p.Message | None]:
            if self._pass is not None:
                return True, p.CommandRefused(
                    session_id=self.session_id, command="move_to", by=msg.by,
                    reason="a pass is running: stop the session first",
                )  # fmt: skip
            if self.held and self.session_id >= 0:
                return True, p.CommandRefused(
                    session_id=self.session_id, command="move_to", by=msg.by,
                    reason=f"the arm is held until the session ends: {self.held}",
                )  # fmt: skip
            try:
                st.move_to((msg.x, msg.y))
            except InvalidCommandError as exc:
                return True, p.CommandRefused(command="move_to", reason=str(exc), by=msg.by)
            self.held = ""  # a clinician's move after the session ends its hold
            return True, None

        return move

    def _advance(
        self,
        commands: list[_Command],
        pending: list[tuple[int, float, float, int, float]],
        rest: bool,
        t: float,
    ) -> tuple[list[_Command], list[p.Message]]:
        """Worker thread: apply commands (in order; a waiting one keeps the rest waiting),
        then the intents of a running pass, then step the station to ``t`` [s]; returns the
        commands still waiting and the replies to publish."""
        st = self.station
        c = self.counters
        if t - st.t > MAX_CATCH_UP_S:
            c.overruns += 1
            c.skipped_s += st.skip_to(t - MAX_CATCH_UP_S)
        replies: list[p.Message] = []
        while commands:
            done, reply = commands[0](st)
            if reply is not None:
                replies.append(reply)
            if not done:
                break
            commands.pop(0)
        st.set_hold(bool(self.held) or self._paused)
        run = self._pass
        if run is not None and not run.started and not st.moving:
            free = not (st.estopped or st.protective_stop or st.held)
            off = float(np.hypot(*(np.asarray(run.start) - st.position[:2])))
            if free and off > 2 * MOVE_TOLERANCE:  # a hold interrupted the move: go on
                st.move_to(run.start)
            else:
                run.started = free
        following = run is not None and run.started and not self._paused and not self.held
        if not following:
            c.intents_outside_pass += len(pending)
            pending = []
            rest = True
        for cls, t_mono, intensity, seq, sent in pending:
            stamp = self.station_time(t_mono)
            try:
                st.submit_intent(cls, stamp, intensity)
            except InvalidCommandError:
                c.intents_invalid += 1
                continue
            if st.t - stamp <= st.config.safety.intent_deadline and not st.estopped:
                c.intents_applied += 1
                age_ms = (st.t - self.station_time(sent)) * 1e3
                c.emg_age_max_ms = max(c.emg_age_max_ms, age_ms)
                c.latency_ms.append((time.monotonic() - sent) * 1e3)
                self.last_intent_seq = seq
        if rest and not st.moving:
            st.submit_intent(0, st.t)
        hand = run.hand if following and run is not None else None
        if hand is not None:
            xy = np.asarray(st.position[:2], dtype=float)
            guided = st.controller.assistance.guidance > 0.0
            closed = st.config.mode is Mode.CLOSED_LOOP
            tracked = hand.update(xy) if guided or closed else None
            if guided:  # the path's nearest point (the tracker's progress) pulls the handle
                near = hand.path.point_at(hand.progress)
                st.set_guide_point((float(near[0]), float(near[1])))
            if closed and tracked is not None:
                target = tracked.target_xy - xy
                norm = float(np.hypot(*target))
                # at the path's end the patient stops pushing (pushing on toward the end
                # point made the hand and the compliant arm circle round it)
                moving = not tracked.done and norm > 1e-6
                st.set_patient_direction(target / norm if moving else np.zeros(2))
        else:
            st.set_guide_point(None)
            if not st.moving:
                st.set_patient_direction(np.zeros(2))
        st.step_until(t)
        return commands, replies

    async def _control(self) -> None:
        period = 1.0 / self.state_hz
        next_state = time.monotonic()
        while True:
            pending, self._pending = self._pending, []
            if self._link_up and not self.peer.connected:
                self._hold("the link to the relay was lost")
            self._link_up = self.peer.connected
            commands = [*self._urgent, *self._commands]
            self._urgent.clear()
            self._commands.clear()
            rest = self._rest_now or not self.peer.connected
            self._rest_now = False
            now = time.monotonic()
            waiting, replies = await asyncio.to_thread(
                self._advance, commands, pending, rest, self.station_time(now)
            )
            self._commands.extendleft(reversed(waiting))
            for reply in replies:
                self.peer.publish(reply)
            if now >= next_state:
                self.publish_state()
                next_state += period
                if next_state < now:
                    next_state = now + period
            await asyncio.sleep(self.tick_s)

    def publish_state(self) -> None:
        """Publish the station's state now."""
        s = self.station.state()
        self.peer.publish(
            p.RobotState(
                x=s.position[0],
                y=s.position[1],
                vx=s.velocity[0],
                vy=s.velocity[1],
                fx=s.ft_force[0],
                fy=s.ft_force[1],
                mode=s.mode,
                estopped=s.estop,
                protective_stop=s.protective_stop,
                intent_cls=s.intent,
                intent_seq=self.last_intent_seq,
                t_sim=s.t,
                t_state=self._t0 + s.t,
                q=[float(v) for v in s.q[:6]],
                paused=self._paused,
                trial=self.trial,
                moving_to_start=self.station.moving,
                held=self.held,
                session_id=self.session_id,
                limits=list(s.limits),
                guidance=self.station.controller.assistance.guidance,
                speed=self.station.controller.assistance.speed,
            )
        )
        self.counters.states_published += 1


def _stop_pass(service: RobotService, st: RobotStation) -> None:
    """Worker thread: no pass any more; a move to its start is abandoned, the hand is idle."""
    if service._pass is not None and st.moving:
        st.cancel_move()
    service._pass = None
    st.set_patient_direction(np.zeros(2))
    st.set_guide_point(None)
    st.set_assistance(0.0, 1.0)  # the paper's settings outside a pass


def _rearm(st: RobotStation) -> tuple[bool, p.Message | None]:
    """Clear a latched emergency or protective stop (the arm stays where it is)."""
    st.reset_estop()
    return True, None
