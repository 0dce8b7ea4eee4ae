"""The robot process: a :class:`myoreach_sim.station.RobotStation` behind a relay peer.

The station runs in real time on the monotonic clock: every ``tick_s`` the intents received
since the last tick are handed to the station and it is stepped (500 Hz control) up to now,
in a worker thread so the event loop keeps serving heartbeats. An intent's ``t_mono`` (when
the host produced it) becomes its station stamp, so the station's own deadline turns an
intent that arrives late into rest. A lost host (its ``presence`` notice, or the relay link
itself going down) is treated as rest at once; an ``estop`` message latches the station's
emergency stop. The state is published on ``robot.state`` at ``state_hz``.

Session events from the dashboard: ``pause`` holds the arm at rest (intents ignored) until
``resume``; ``reset`` (detail ``{"x": .., "y": ..}`` [m], optional) puts the arm at rest at
that point and clears a latched emergency or protective stop. ``estop_reset`` (the API's
``POST /api/v1/station/estop-reset``) clears the stops without moving the arm or its clock.

A latched stop is cleared only by those two deliberate resets (ISO 13850: resetting an
emergency stop is its own action, and starting is another). A ``session_start`` never clears
it: while a stop is latched the robot answers ``start_refused`` and the arm stays stopped.
A ``session_start`` switches the station to the session's training mode (its detail's
``mode``) if the arm is at rest; otherwise the robot answers ``mode_refused``.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np

from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.tasks import PathTracker, get_path
from myoreach_sim.controller import Mode
from myoreach_sim.station import InvalidCommandError, RobotStation

SUBSCRIPTIONS: tuple[str, ...] = ("intent", "estop", "presence", "session.event")
#: Detail of the robot's ``start_refused`` answer to a ``session_start`` while a stop is latched.
START_REFUSED: Final[str] = (
    "the robot's emergency or protective stop is latched: reset it before starting a session"
)


@dataclass
class RobotCounters:
    """What the robot did with what it received."""

    intents_received: int = 0
    intents_applied: int = 0
    intents_stale: int = 0
    intents_invalid: int = 0
    host_lost: int = 0
    states_published: int = 0
    latency_ms: list[float] = field(default_factory=list)
    """Per applied intent: EMG chunk sent by the sensor -> intent handed to the controller."""

    def summary(self) -> dict[str, Any]:
        """JSON-able counters with latency percentiles instead of the raw list."""
        out: dict[str, Any] = {k: v for k, v in asdict(self).items() if k != "latency_ms"}
        lat = np.asarray(self.latency_ms)
        out["latency_ms"] = {
            "n": int(lat.size),
            "p50": float(np.percentile(lat, 50)) if lat.size else None,
            "p99": float(np.percentile(lat, 99)) if lat.size else None,
        }
        return out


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
        self._hand: PathTracker | None = None
        self._rest_now = False
        self._estop = False
        self._paused = False
        self._reset: tuple[float, float] | None = None
        self._reset_due = False
        self._rearm_due = False
        self._start_due: int | None = None  # session id of a session_start to check
        self._start_refused: int | None = None
        # training mode asked for by the last session_start: (session id, mode)
        self._mode_due: tuple[int, str] | None = None
        self._mode_refused: tuple[int, str] | None = None
        self.last_intent_seq = -1

    def station_time(self, t_mono: float) -> float:
        """Station clock [s] of a monotonic time [s]."""
        return t_mono - self._t0

    async def run(self) -> None:
        """Serve until cancelled (a task group owns the inbox and control loops)."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._inbox())
            tg.create_task(self._control())

    async def _inbox(self) -> None:
        deadline = self.station.config.safety.intent_deadline
        c = self.counters
        while True:
            msg = await self.peer.recv()
            if isinstance(msg, p.Intent):
                c.intents_received += 1
                stamp = self.station_time(msg.t_mono)
                if self.station_time(time.monotonic()) - stamp > deadline:
                    c.intents_stale += 1
                sent = msg.stamps.get("emg_sent", msg.t_mono)
                self._pending.append((msg.cls, stamp, msg.intensity, msg.seq, sent))
            elif isinstance(msg, p.Estop):
                self._estop = True
            elif isinstance(msg, p.SessionEvent):
                self._session_event(msg)
            elif (
                isinstance(msg, p.PeerStatus)
                and msg.role == "host"
                and not msg.alive
                and not self.peer.alive("host")
            ):
                c.host_lost += 1
                self._rest_now = True

    def _session_event(self, msg: p.SessionEvent) -> None:
        """Closed loop: the simulated hand follows the trial's path; answer stats requests."""
        if msg.kind == "session_start":
            self._start_due = msg.session_id
            mode = _session_mode(msg.detail)
            if mode is not None:
                self._mode_due = (msg.session_id, mode)
        elif msg.kind == "trial_start":  # the hand follows the path in closed loop
            name = msg.detail.split(":", 1)[-1]
            try:
                self._hand = PathTracker(get_path(name))
            except ValueError:
                self._hand = None
        elif msg.kind == "trial_end":
            self._hand = None
        elif msg.kind in ("pause", "resume"):
            self._paused = msg.kind == "pause"
        elif msg.kind == "estop_reset":
            self._rearm_due = True
        elif msg.kind == "reset":
            self._reset = _reset_point(msg.detail)
            self._reset_due = True
        elif msg.kind == "session_end":
            detail = json.dumps(self.counters.summary())
            self.peer.publish(p.SessionEvent(session_id=msg.session_id, kind="robot_stats",
                                             detail=detail))  # fmt: skip

    def _advance(
        self,
        pending: list[tuple[int, float, float, int, float]],
        rest: bool,
        estop: bool,
        t: float,
        reset: tuple[bool, tuple[float, float] | None] | None = None,
        rearm: bool = False,
        mode: tuple[int, str] | None = None,
        start: int | None = None,
    ) -> None:
        """Worker thread: apply commands, then step the station to ``t`` [s]."""
        st = self.station
        c = self.counters
        if rearm:
            st.reset_estop()
        if mode is not None:
            try:
                st.set_mode(mode[1])  # the session's mode (only at rest)
            except InvalidCommandError as exc:
                self._mode_refused = (mode[0], str(exc))
        if reset is not None:
            try:
                st.reset(reset[1])
            except ValueError:
                st.reset()
            st.reset_estop()
            self._t0 = time.monotonic() - st.t
            t = self.station_time(time.monotonic())
            pending = []  # stamped on the old clock
        if estop:
            st.estop()
        if start is not None and (st.estopped or st.protective_stop):
            self._start_refused = start  # a new session does not clear a stop
        if self._paused:
            pending = []
            rest = True
        for cls, stamp, intensity, seq, sent in pending:
            try:
                st.submit_intent(cls, stamp, intensity)
            except InvalidCommandError:
                c.intents_invalid += 1
                continue
            if st.t - stamp <= st.config.safety.intent_deadline and not st.estopped:
                c.intents_applied += 1
                c.latency_ms.append((time.monotonic() - sent) * 1e3)
                self.last_intent_seq = seq
        if rest:
            st.submit_intent(0, st.t)
        if self._hand is not None and st.config.mode is Mode.CLOSED_LOOP:
            xy = np.asarray(st.position[:2], dtype=float)
            target = self._hand.update(xy).target_xy - xy
            norm = float(np.hypot(*target))
            st.set_patient_direction(target / norm if norm > 1e-6 else np.zeros(2))
        st.step_until(t)

    async def _control(self) -> None:
        period = 1.0 / self.state_hz
        next_state = time.monotonic()
        while True:
            pending, self._pending = self._pending, []
            rest = self._rest_now or not self.peer.connected
            self._rest_now = False
            estop, self._estop = self._estop, False
            reset = (True, self._reset) if self._reset_due else None
            self._reset_due = False
            rearm, self._rearm_due = self._rearm_due, False
            mode, self._mode_due = self._mode_due, None
            start, self._start_due = self._start_due, None
            now = time.monotonic()
            t = self.station_time(now)
            await asyncio.to_thread(
                self._advance, pending, rest, estop, t, reset, rearm, mode, start
            )
            if self._start_refused is not None:
                sid, self._start_refused = self._start_refused, None
                self.peer.publish(
                    p.SessionEvent(session_id=sid, kind="start_refused", detail=START_REFUSED)
                )
            if self._mode_refused is not None:
                sid, why = self._mode_refused
                self._mode_refused = None
                self.peer.publish(p.SessionEvent(session_id=sid, kind="mode_refused", detail=why))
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
                q=[float(v) for v in s.q[:6]],
                paused=self._paused,
            )
        )
        self.counters.states_published += 1


def _reset_point(detail: str) -> tuple[float, float] | None:
    """The ``(x, y)`` [m] of a ``reset`` event's JSON detail, ``None`` if absent or bad."""
    try:
        d = json.loads(detail) if detail else {}
        xy = (float(d["x"]), float(d["y"]))
    except (ValueError, KeyError, TypeError):
        return None
    return xy if all(np.isfinite(xy)) else None


def _session_mode(detail: str) -> str | None:
    """The training mode named in a ``session_start`` detail (JSON with ``mode``), if any."""
    try:
        info = json.loads(detail)
    except ValueError:
        return None
    mode = info.get("mode") if isinstance(info, dict) else None
    return mode if isinstance(mode, str) else None
