"""The station recorder: runs each session (its :mod:`~myoreach.live.conductor`) and records
everything it streams, as it arrives.

It reads the relay's journal (a ``lossless`` peer): no publisher ever waits for it, and
after a link loss it resumes from the last frame it received; frames the journal no longer
held are stored as a gap (``data_gap`` event) instead of vanishing. Raw EMG chunks, robot
states, intents and session messages are buffered (:class:`~myoreach.live.recording.
SessionRecording`) and written in batches (every ``batch_s`` or ``batch_rows``), each batch
one transaction in a worker thread, so a crash of any process loses at most the recorder's
last unwritten batch and nothing that was committed.

A ``start_session`` request starts a session when no other runs and its row is planned (it
is marked running through the services layer); the conductor then runs its passes and
ends it. A failing message (a database error, a bug) is logged and skipped: it never
takes the recorder, hence the station, down. At start-up the recorder closes, as
``interrupted`` with their open pass stored, the sessions of its station that a crash left
running (:func:`myoreach.services.sessions.close_abandoned`).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import asdict
from typing import Any, Final

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from myoreach import protocol as p
from myoreach.live.conductor import STATION_ROLES, SessionConductor
from myoreach.live.peer import Peer
from myoreach.live.recording import SessionRecording, event_payload
from myoreach.services import sessions as services
from myoreach.services.sessions import PassOutcome, SessionRuleError
from myoreach.tasks.assistance import AssistanceSettings, PassAssistance

SUBSCRIPTIONS: Final[tuple[str, ...]] = (
    "emg",
    "intent",
    "robot.state",
    "session.event",
    "presence",
    "estop",
)
#: Messages stored as session events, by the ``kind`` of their row.
_EVENT_KINDS: Final[dict[type[p.Message], str]] = {
    p.SessionStop: "session_stop",
    p.Pause: "pause",
    p.Resume: "resume",
    p.EstopReset: "estop_reset",
    p.MoveTo: "move_to",
    p.Estop: "estop",
    p.HostStatus: "host_status",
    p.CommandRefused: "command_refused",
    p.PeerStats: "peer_stats",
    p.EmgDone: "emg_done",
    p.PatientIntent: "patient_intent",
    p.SessionStart: "session_start",
    p.TrialStart: "trial_start",
    p.TrialEnd: "trial_end",
    p.SessionEnd: "session_end",
    p.TrialResult: "trial_result",
    p.DataGap: "data_gap",
}

#: Roles whose loss is stored with the session (the API's short links come and go).
_WATCHED_ROLES: Final[frozenset[str]] = STATION_ROLES | {"dashboard", "recorder"}

_log = logging.getLogger("myoreach.recorder")


class _ServicesStore:
    """The conductor's :class:`~myoreach.live.conductor.PassStore`: the services layer,
    in worker threads, after the session's buffered rows are written. A failing write is
    logged and counted, never raised: the conductor still ends the pass and the session."""

    def __init__(
        self,
        factory: sessionmaker[Session],
        recording: SessionRecording,
        on_error: Callable[[], None],
    ) -> None:
        self.factory = factory
        self.recording = recording
        self._on_error = on_error

    async def begin_pass(
        self,
        session_id: int,
        index: int,
        path: str,
        t_start: float,
        assistance: PassAssistance,
        note: str,
    ) -> None:
        try:
            await asyncio.to_thread(
                self._call, services.begin_pass, session_id, index, path, t_start,
                assistance=assistance, note=note,
            )  # fmt: skip
        except Exception:
            self._failed(f"session {session_id}: pass {index} not begun")

    async def end_pass(
        self,
        session_id: int,
        index: int,
        status: str,
        t_end: float,
        reason: str,
        trajectory: tuple[list[float], list[tuple[float, float]]],
    ) -> PassOutcome:
        t = np.asarray(trajectory[0], dtype=np.float64)
        xy = np.asarray(trajectory[1], dtype=np.float64).reshape(-1, 2)

        def store(db: Session) -> PassOutcome:
            return services.end_pass(db, session_id, index, status, t_end=t_end, reason=reason,
                                     t=t, xy=xy)  # fmt: skip

        try:
            await self.recording.flush()
            return await asyncio.to_thread(self._run, store)
        except Exception:  # e.g. the pass already ended, or the database refuses
            self._failed(f"session {session_id}: pass {index} not stored")
            return PassOutcome(index, status, None)

    async def finish(self, session_id: int, status: str, reason: str) -> None:
        try:
            await self.recording.flush()
            await asyncio.to_thread(
                self._call, services.finish_session, session_id, status, reason=reason
            )
        except Exception:
            self._failed(f"session {session_id}: end ({status}) not stored")

    def _failed(self, what: str) -> None:
        self._on_error()
        _log.exception("recorder: %s", what)

    def _run(self, fn: Callable[[Session], PassOutcome]) -> PassOutcome:
        with self.factory() as db:
            return fn(db)

    def _call(self, fn: Callable[..., object], *args: Any, **kwargs: Any) -> None:
        with self.factory() as db:
            fn(db, *args, **kwargs)


class StationRecorder:
    """The recorder of a station that runs many sessions, one at a time.

    Args:
        peer: the recorder's relay peer (role ``recorder``, ``lossless``,
            :data:`SUBSCRIPTIONS`).
        factory: SQLAlchemy session factory of the database.
        station_id: this station's name in the sessions it records.
        batch_s: longest time a received row waits before it is written [s]; also the
            period of the session state's publication.
        batch_rows: rows that trigger a write at once.
    """

    def __init__(
        self,
        peer: Peer,
        factory: sessionmaker[Session],
        station_id: str = "main",
        batch_s: float = 0.2,
        batch_rows: int = 500,
    ) -> None:
        self.peer = peer
        self.factory = factory
        self.station_id = station_id
        self.batch_s = batch_s
        self.batch_rows = batch_rows
        self.recording: SessionRecording | None = None
        self.conductor: SessionConductor | None = None
        self.sessions: list[int] = []
        self.closed_at_start: list[int] = []
        self.errors = 0
        self.last_state: p.SessionState | None = None
        self._pending_end: p.SessionEnd | None = None
        self._serial = asyncio.Lock()
        """Messages and the periodic checks reach the conductor one at a time."""

    # ------------------------------------------------------------ lifecycle

    async def run(self) -> None:
        """Close what a crash left running, then record until cancelled."""
        self.closed_at_start = await asyncio.to_thread(self._close_abandoned)
        for sid in self.closed_at_start:
            self.peer.publish(p.SessionEnd(session_id=sid, status="interrupted",
                                           reason=ABANDONED_REASON))  # fmt: skip
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._inbox())
                tg.create_task(self._periodic())
        finally:
            await asyncio.shield(self._shut_down())

    async def _shut_down(self) -> None:
        """The recorder is stopped (the station shuts down): a running session ends
        ``interrupted`` with its open pass stored, and everything buffered is written."""
        cond = self.conductor
        try:
            if cond is not None and cond.active:
                await cond.abort("the station was stopped while the session ran")
                await self._after(cond)
            if self.recording is not None:
                await self.recording.flush()
        except Exception:
            _log.exception("recorder: shutting down")

    def _close_abandoned(self) -> list[int]:
        with self.factory() as db:
            return services.close_abandoned(db, reason=ABANDONED_REASON,
                                            station_id=self.station_id)  # fmt: skip

    async def _periodic(self) -> None:
        while True:
            await asyncio.sleep(self.batch_s)
            try:
                async with self._serial:
                    if self.conductor is not None:
                        await self.conductor.tick()
                        self._publish_state()
                        await self._after(self.conductor)
                if self.recording is not None:
                    await self.recording.flush()
            except Exception:  # a failing write is logged; the recorder goes on
                self.errors += 1
                _log.exception("recorder: periodic write failed")

    async def _inbox(self) -> None:
        while True:
            msg = await self.peer.recv()
            try:
                async with self._serial:
                    await self.handle(msg)
            except Exception:  # one bad message never takes the recorder down
                self.errors += 1
                _log.exception("recorder: %s not handled", type(msg).__name__)

    # ------------------------------------------------------------ messages

    async def handle(self, msg: p.Message) -> None:
        """Route one message to the running session's recording and conductor."""
        if isinstance(msg, p.StartSession):
            await self._start(msg)
            return
        if isinstance(msg, p.PeerStatus) and msg.alive and msg.role == "dashboard":
            self._publish_state()  # a (re)joining dashboard learns where the session stands
        rec, cond = self.recording, self.conductor
        if isinstance(msg, p.JournalGap):
            self._journal_gap(msg)
            return
        if rec is None or cond is None:
            return
        if isinstance(msg, p.EmgChunk):
            for gap in rec.add_emg(msg):
                self.peer.publish(gap)
        elif isinstance(msg, p.RobotState):
            rec.add_robot(msg)
            await cond.on_robot_state(msg)
        elif isinstance(msg, p.Intent):
            rec.add_intent(msg)
        elif isinstance(msg, p.PeerStatus):
            if msg.alive:
                cond.on_peer_joined(msg.role)
            elif msg.role in _WATCHED_ROLES:
                rec.add_event("peer_lost", {"role": msg.role, "name": msg.name},
                              rec.session_time(msg.t_mono))  # fmt: skip
                await cond.on_peer_lost(msg.role, msg.name, msg.t_mono)
        elif type(msg) in _EVENT_KINDS and _session_of(msg) in (cond.session_id, -1):
            rec.add_message(_EVENT_KINDS[type(msg)], msg)
            await self._to_conductor(cond, msg)
        await self._after(cond)
        if self.recording is rec and len(rec) >= self.batch_rows:
            await rec.flush()

    async def _to_conductor(self, cond: SessionConductor, msg: p.Message) -> None:
        if isinstance(msg, p.Estop):
            await cond.on_estop(msg.reason, msg.t_mono)
        elif isinstance(msg, p.SessionStop):
            await cond.on_stop(msg.by, msg.t_mono)
        elif isinstance(msg, p.Pause):
            cond.on_pause(True, msg.reason)
        elif isinstance(msg, p.Resume):
            cond.on_pause(False)
        elif isinstance(msg, p.HostStatus):
            await cond.on_host_status(msg)
        elif isinstance(msg, p.CommandRefused):
            await cond.on_refused(msg)

    def _journal_gap(self, msg: p.JournalGap) -> None:
        """Frames of the station were lost on the way to the recorder: store and say so."""
        rec = self.recording
        if rec is None:
            return
        t = rec.session_time(p.now())
        gap = p.DataGap(session_id=rec.session_id, stream="journal", n_samples=-1, t=max(0.0, t))
        rec.add_event("data_gap", {**event_payload(gap), "journal_first": msg.first,
                                   "journal_last": msg.last, "reason": msg.reason},
                      max(0.0, t))  # fmt: skip
        self.peer.publish(gap)

    async def _start(self, msg: p.StartSession) -> None:
        sid = msg.session_id
        if self.conductor is not None and self.conductor.active:
            self.peer.publish(p.CommandRefused(
                session_id=sid, command="start_session", by=msg.by,
                reason=f"session {self.conductor.session_id} is running on this station",
            ))  # fmt: skip
            return
        try:
            assistance = await asyncio.to_thread(self._mark_started, msg)
        except SessionRuleError as exc:
            self.peer.publish(p.CommandRefused(session_id=sid, command="start_session",
                                               by=msg.by, reason=str(exc)))  # fmt: skip
            return
        plan = p.SessionStart(**{f: getattr(msg, f) for f in msg.__struct_fields__
                                 if f not in ("v", "t_mono", "seq")},
                              assistance=p.Assistance(**assistance.as_dict()))  # fmt: skip
        self.peer.publish(plan)  # stamps plan.t_mono: the session's time 0
        rec = SessionRecording(self.factory, sid, plan.t_mono)
        rec.add_event("session_start", event_payload(plan), 0.0)
        store = _ServicesStore(self.factory, rec, self._count_error)
        cond = SessionConductor(plan, store, self._publish_recorded,
                                lambda: self.peer.alive("host"))  # fmt: skip
        self.recording, self.conductor = rec, cond
        self.sessions.append(sid)
        await cond.start()
        self._publish_state()
        await self._after(cond)

    def _count_error(self) -> None:
        self.errors += 1

    def _mark_started(self, msg: p.StartSession) -> AssistanceSettings:
        """Mark the session running; its assistance settings, as stored with it."""
        with self.factory() as db:
            services.mark_running(db, msg.session_id, actor=msg.by or "station",
                                  station={"station_id": self.station_id})  # fmt: skip
            return services.session_assistance(services.session_or_error(db, msg.session_id))

    def _publish_recorded(self, msg: p.Message) -> None:
        """Publish a conductor's message and store it with the session; the session's end
        is published only once everything of the session is written (:meth:`_after`)."""
        if isinstance(msg, p.SessionEnd):
            self._pending_end = msg
            return
        self.peer.publish(msg)
        rec = self.recording
        kind = _EVENT_KINDS.get(type(msg))
        if rec is not None and kind is not None:
            rec.add_message(kind, msg)

    def _publish_state(self) -> None:
        cond = self.conductor
        state = cond.state() if cond is not None else self.last_state
        if state is None:
            return
        self.last_state = state
        self.peer.publish(state)

    async def _after(self, cond: SessionConductor) -> None:
        """Once the conductor ended its session: write the rest (its end event included),
        then announce the end and the counts, so whoever sees the end can read it all."""
        if cond.active or cond is not self.conductor or self.recording is None:
            return
        rec = self.recording
        self.recording = None
        self.conductor = None
        end, self._pending_end = self._pending_end, None
        if end is not None:
            self.peer.stamp(end)
            rec.add_message("session_end", end)
        try:
            await rec.flush()
        except Exception:  # what could not be written is lost; the next session is not
            self.errors += 1
            _log.exception("recorder: the last rows of session %s not written", cond.session_id)
        self.last_state = cond.state()
        self.peer.publish(self.last_state)
        if end is not None:
            self.peer.publish_frame(p.encode(end))  # stamped above: its time is the row's
        counters = {**asdict(rec.counters), "errors": self.errors,
                    "journal_gaps": self.peer.journal_gaps}  # fmt: skip
        self.peer.publish(p.PeerStats(session_id=cond.session_id, role="recorder",
                                      counters=counters))  # fmt: skip


#: End reason of a session a crash left running.
ABANDONED_REASON: Final[str] = (
    "the station stopped or its recorder restarted while the session ran"
)


def _session_of(msg: p.Message) -> int:
    sid = getattr(msg, "session_id", -1)
    return sid if isinstance(sid, int) else -1
