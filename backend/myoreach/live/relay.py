"""The station's relay: a WebSocket server forwarding published messages to subscribers.

A peer connects, sends :class:`~myoreach.protocol.Hello` (role + its credential for
that role, :mod:`myoreach.live.credentials`) as its first frame and gets a
:class:`~myoreach.protocol.Welcome`. Afterwards every data
message it sends is validated and forwarded, unchanged, to the peers subscribed to its topic.

No subscriber, however slow, delays another or the publisher: forwarding never waits.

- A queue subscriber has its own bounded :class:`~myoreach.live.queues.OutboundQueue`;
  the safety and session topics (e-stop, session start/stop/pause/reset) go ahead of bulk
  data, bulk data is dropped oldest-first (or latest-wins) when the subscriber lags.
- A journal subscriber (the recorder: ``Hello.journal``) reads the relay's
  :class:`~myoreach.live.journal.Journal` from its own cursor; after a link loss it resumes
  from the last frame it received. One that falls further behind than the journal holds,
  or more than ``journal_max_lag_s``, is disconnected, and what it missed is counted and
  reported to it (:class:`~myoreach.protocol.JournalGap`) when it comes back.

The relay sends heartbeats every ``heartbeat_s`` and drops a peer silent for its timeout,
announcing it on the ``presence`` topic. A frame that is malformed (including a NaN or an
out-of-range number), oversized, of another protocol version or not allowed for the peer's
role is answered with an :class:`~myoreach.protocol.ErrorReply` and dropped; the
connection stays open. A connection that fails to authenticate gets an error reply and is
closed (code 1008).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import secrets
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Final

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from myoreach import protocol as p
from myoreach.live.credentials import credential_roles
from myoreach.live.journal import Journal
from myoreach.live.queues import ROLE_POLICY, TOPIC_POLICY, OutboundQueue, QueueClosedError
from myoreach.live.settings import LiveSettings

#: Message types each role may publish.
PUBLISH_RIGHTS: Final[dict[str, frozenset[type[p.Message]]]] = {
    "sensor": frozenset({p.EmgChunk, p.EmgDone, p.CommandRefused, p.PeerStats,
                         p.PatientIntent}),
    "host": frozenset({p.Intent, p.HostStatus, p.PeerStats}),
    "robot": frozenset({p.RobotState, p.CommandRefused, p.PeerStats}),
    "dashboard": frozenset(
        {
            p.Estop,
            p.ManualInput,
            p.StartSession,
            p.SessionStop,
            p.Pause,
            p.Resume,
            p.EstopReset,
            p.MoveTo,
        }
    ),
    "recorder": frozenset(
        {
            p.SessionStart,
            p.TrialStart,
            p.TrialEnd,
            p.SessionEnd,
            p.SessionState,
            p.TrialResult,
            p.DataGap,
            p.CommandRefused,
            p.Pause,
            p.PeerStats,
        }
    ),
    "api": frozenset(
        {
            p.Estop,
            p.StartSession,
            p.SessionStop,
            p.Pause,
            p.Resume,
            p.EstopReset,
            p.MoveTo,
        }
    ),
}

#: Messages that stop or hold the arm: ahead of bulk data in every subscriber's queue.
URGENT_TYPES: Final[frozenset[type[p.Message]]] = frozenset({
    p.Estop, p.EstopReset, p.SessionStop, p.Pause, p.Resume, p.MoveTo, p.TrialEnd,
})  # fmt: skip

#: Topics the journal keeps (everything but the relay's own periodic statistics).
JOURNAL_TOPICS: Final[frozenset[str]] = frozenset(p.TOPICS) - {p.RelayStats.TOPIC}

#: Frames up to this multiple of ``max_frame_bytes`` are read and refused with an error reply;
#: larger ones make the WebSocket layer close the connection (code 1009).
_READ_LIMIT_FACTOR: Final[int] = 4

#: The relay's reader yields to the other tasks after this many frames of one peer in a row
#: (a flooding peer cannot starve the others, e-stops included).
_FAIR_BURST: Final[int] = 16


def _source(peer: _Peer) -> str:
    """Who published a journaled frame: the same across a peer's reconnections."""
    return f"{peer.role}:{peer.name}"


class RelayConfigError(ValueError):
    """The relay cannot start with these settings."""


@dataclass
class _Peer:
    peer_id: int
    role: str
    name: str
    ws: ServerConnection
    queue: OutboundQueue
    topics: set[str]
    last_rx: float
    timeout_s: float
    journal: bool = False
    cursor: int = 0
    """Journal subscribers: number of the next journal frame to send."""
    lag_notice: tuple[int, int] | None = None
    """Journal subscribers: a gap (first, last) to report before the next frame."""
    resumed: bool = False
    """Journal subscribers: resumed after an earlier connection (of this relay run)."""


@dataclass
class RelayCounters:
    """Running totals of the relay (see :class:`~myoreach.protocol.RelayStats`)."""

    frames_in: int = 0
    frames_forwarded: int = 0
    frames_rejected: int = 0
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    journal_lost: int = 0
    peers_timed_out: int = 0
    journal_dropped_peers: int = 0
    """Journal subscribers disconnected for lagging too far behind."""


class Relay:
    """The relay of one station.

    Args:
        settings: host, port, token, frame limit, heartbeat interval and timeout, journal.

    Use :meth:`run` (in a task group) or ``async with Relay(s).running() as relay:``;
    :attr:`port` is the bound port once started.
    """

    def __init__(self, settings: LiveSettings) -> None:
        token = settings.station_token.get_secret_value()
        if not token:
            raise RelayConfigError(
                "no station token: set MYOREACH_STATION_TOKEN (peers must present it)"
            )
        self._settings = settings
        self._token = token
        self._peers: dict[int, _Peer] = {}
        self._ids = itertools.count(1)
        self._seq = itertools.count()
        self.epoch = secrets.token_hex(8)
        self.journal = Journal(settings.journal_frames, settings.journal_bytes)
        self.counters = RelayCounters()
        self._server: Server | None = None
        self._main_task: asyncio.Task[None] | None = None
        self._started = asyncio.Event()

    @property
    def port(self) -> int:
        """TCP port the relay listens on (after start)."""
        if self._server is None:
            raise RuntimeError("relay not started")
        return int(self._server.sockets[0].getsockname()[1])

    @property
    def url(self) -> str:
        """WebSocket URL of the running relay."""
        return f"ws://{self._settings.relay_host}:{self.port}"

    @property
    def peers(self) -> list[tuple[int, str, str]]:
        """Connected peers as ``(peer_id, role, name)``."""
        return [(q.peer_id, q.role, q.name) for q in self._peers.values()]

    def dropped(self) -> int:
        """Frames dropped so far by the queues of connected peers."""
        return sum(q.queue.dropped for q in self._peers.values())

    @asynccontextmanager
    async def running(self) -> AsyncIterator[Relay]:
        """Run the relay for the duration of an ``async with`` block; yields once it listens."""
        async with asyncio.TaskGroup() as tg:
            main = tg.create_task(self.run())
            self._main_task = main
            started = tg.create_task(self._started.wait())
            await asyncio.wait({main, started}, return_when=asyncio.FIRST_COMPLETED)
            if main.done():
                started.cancel()
                main.result()
            try:
                yield self
            finally:
                main.cancel()

    async def stop(self) -> None:
        """Stop a relay started with :meth:`running` early (connections are closed)."""
        if self._main_task is not None:
            self._main_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._main_task

    async def run(self) -> None:
        """Serve until cancelled; a task group owns the stats task."""
        s = self._settings
        async with (
            serve(
                self._handle,
                s.relay_host,
                s.relay_port,
                max_size=s.max_frame_bytes * _READ_LIMIT_FACTOR,
                ping_interval=None,
                compression=None,
                close_timeout=1.0,
            ) as server,
            asyncio.TaskGroup() as tg,
        ):
            self._server = server
            tg.create_task(self._stats())
            self._started.set()
            await asyncio.Future()

    # ------------------------------------------------------------ per-connection handling

    async def _handle(self, ws: ServerConnection) -> None:
        peer = await self._authenticate(ws)
        if peer is None:
            return
        if p.PeerStatus.TOPIC in peer.topics and not peer.resumed:
            # the roster, ahead of what follows (a resuming journal subscriber replays it)
            for other in list(self._peers.values()):
                peer.queue.put_control(self._status_frame(other, alive=True))
        self._peers[peer.peer_id] = peer
        if peer.journal:
            self.journal.listen(peer.queue.wake)
        self._announce(peer, alive=True)
        try:
            async with asyncio.TaskGroup() as tg:
                writer = tg.create_task(self._writer(peer))
                watchdog = tg.create_task(self._watchdog(peer))
                try:
                    await self._reader(peer)
                finally:
                    writer.cancel()
                    watchdog.cancel()
        finally:
            self._peers.pop(peer.peer_id, None)
            self.journal.unlisten(peer.queue.wake)
            peer.queue.close()
            self._announce(peer, alive=False)

    async def _authenticate(self, ws: ServerConnection) -> _Peer | None:
        s = self._settings
        try:
            async with asyncio.timeout(s.hello_timeout_s):
                frame = await ws.recv()
        except (TimeoutError, ConnectionClosed):
            await self._refuse(ws, "unauthenticated", "no hello received in time")
            return None
        msg = self._check_frame(frame)
        if isinstance(msg, p.ErrorReply):
            await self._refuse(ws, msg.code, msg.detail, msg.ref_seq)
            return None
        if not isinstance(msg, p.Hello):
            await self._refuse(ws, "unauthenticated", "first frame must be hello", msg.seq)
            return None
        roles = credential_roles(self._token, msg.token)
        if not roles:
            await self._refuse(ws, "unauthenticated", "bad station token", msg.seq)
            return None
        if msg.role not in roles:
            await self._refuse(
                ws, "unauthenticated", f"this credential is not for role {msg.role}", msg.seq
            )
            return None
        unknown = sorted(set(msg.subscribe) - set(p.TOPICS))
        if unknown:
            await self._refuse(ws, "malformed", f"unknown topics {unknown}", msg.seq)
            return None
        peer = _Peer(
            peer_id=next(self._ids),
            role=msg.role,
            name=msg.name,
            ws=ws,
            queue=OutboundQueue(ROLE_POLICY[msg.role], s.queue_size, TOPIC_POLICY.get(msg.role)),
            topics=set(msg.subscribe),
            last_rx=asyncio.get_running_loop().time(),
            timeout_s=min(max(msg.timeout_s, s.heartbeat_timeout_s), s.max_peer_timeout_s),
            journal=msg.journal,
        )
        if peer.journal:
            self._place_cursor(peer, msg)
        welcome = p.Welcome(
            peer_id=peer.peer_id,
            heartbeat_s=s.heartbeat_s,
            timeout_s=peer.timeout_s,
            max_frame_bytes=s.max_frame_bytes,
            epoch=self.epoch,
            journal_next=peer.cursor if peer.journal else self.journal.next,
            t_mono=p.now(),
            seq=next(self._seq),
        )
        peer.queue.put_control(p.encode(welcome))
        return peer

    def _place_cursor(self, peer: _Peer, hello: p.Hello) -> None:
        """A journal subscriber resumes after ``resume_after`` of this epoch, else starts now."""
        j = self.journal
        if hello.resume_epoch != self.epoch or hello.resume_after < 0:
            peer.cursor = j.next
            return
        peer.resumed = True
        peer.cursor = min(hello.resume_after + 1, j.next)
        if peer.cursor < j.first:
            peer.lag_notice = (peer.cursor, j.first - 1)
            self.counters.journal_lost += j.first - peer.cursor
            peer.cursor = j.first

    async def _refuse(
        self, ws: ServerConnection, code: p.ErrorCode, detail: str, ref_seq: int = -1
    ) -> None:
        self._count_reject(code)
        try:
            await ws.send(p.encode(self._error(code, detail, ref_seq)))
            await ws.close(1008, code)
        except ConnectionClosed:
            pass

    def _error(self, code: p.ErrorCode, detail: str, ref_seq: int) -> p.ErrorReply:
        return p.ErrorReply(
            code=code, detail=detail[:2000], ref_seq=ref_seq, t_mono=p.now(), seq=next(self._seq)
        )

    def _count_reject(self, code: str) -> None:
        c = self.counters
        c.frames_rejected += 1
        c.rejected_by_code[code] = c.rejected_by_code.get(code, 0) + 1

    def _check_frame(self, frame: str | bytes) -> p.Message | p.ErrorReply:
        """Decode a frame, or return the (not yet counted) error reply that refuses it."""
        self.counters.frames_in += 1
        if isinstance(frame, str):
            return self._error("malformed", "text frame; the protocol is binary", -1)
        if len(frame) > self._settings.max_frame_bytes:
            return self._error(
                "oversized",
                f"frame of {len(frame)} bytes > limit {self._settings.max_frame_bytes}",
                -1,
            )
        try:
            return p.decode(frame)
        except p.ProtocolError as exc:
            return self._error(exc.code, exc.detail, -1)

    async def _reader(self, peer: _Peer) -> None:
        loop = asyncio.get_running_loop()
        burst = 0
        try:
            async for frame in peer.ws:
                peer.last_rx = loop.time()
                msg = self._check_frame(frame)
                if isinstance(msg, p.ErrorReply):
                    self._reject(peer, msg)
                else:
                    self._dispatch(peer, msg, frame)
                burst += 1
                if burst >= _FAIR_BURST:
                    burst = 0
                    await asyncio.sleep(0)
        except ConnectionClosed:
            return

    def _reject(self, peer: _Peer, err: p.ErrorReply) -> None:
        self._count_reject(err.code)
        peer.queue.put_control(p.encode(err))

    def _dispatch(self, peer: _Peer, msg: p.Message, frame: str | bytes) -> None:
        if isinstance(msg, p.Heartbeat):
            return
        if isinstance(msg, p.Subscribe):
            unknown = sorted(set(msg.topics) - set(p.TOPICS))
            if unknown:
                self._reject(peer, self._error("malformed", f"unknown topics {unknown}", msg.seq))
                return
            peer.topics = set(msg.topics)
            return
        topic = p.topic_of(msg)
        if topic is None or isinstance(msg, p.PeerStatus | p.RelayStats):
            self._reject(
                peer, self._error("unexpected", f"{type(msg).__name__} not valid here", msg.seq)
            )
            return
        if type(msg) not in PUBLISH_RIGHTS[peer.role]:
            self._reject(
                peer,
                self._error(
                    "forbidden", f"role {peer.role} may not publish {type(msg).__name__}", msg.seq
                ),
            )
            return
        assert isinstance(frame, bytes)
        self._forward(topic, frame, exclude=peer.peer_id, source=_source(peer),
                      urgent=type(msg) in URGENT_TYPES)  # fmt: skip

    def _forward(
        self, topic: str, frame: bytes, exclude: int = -1, source: str = "", urgent: bool = False
    ) -> None:
        """Put ``frame`` on every subscriber's queue and in the journal; never waits."""
        if topic in JOURNAL_TOPICS:
            self.journal.append(topic, frame, source)  # wakes the journal subscribers
        for sub in list(self._peers.values()):
            if sub.peer_id == exclude or topic not in sub.topics or sub.journal:
                continue
            try:
                sub.queue.put(topic, frame, urgent)
            except QueueClosedError:
                continue
            self.counters.frames_forwarded += 1

    async def _writer(self, peer: _Peer) -> None:
        try:
            while True:
                frame = peer.queue.get_nowait()
                if frame is None and peer.journal:
                    frame = self._next_journal_frame(peer)
                if frame is None:
                    await peer.queue.wait()
                    continue
                await peer.ws.send(frame)
        except (QueueClosedError, ConnectionClosed):
            return

    def _next_journal_frame(self, peer: _Peer) -> bytes | None:
        """The next frame for a journal subscriber: a pending gap notice, else its next
        subscribed journal frame wrapped in :class:`~myoreach.protocol.Journaled`."""
        j = self.journal
        if peer.cursor < j.first:  # fell behind what the journal holds
            lost = (peer.cursor, j.first - 1)
            self.counters.journal_lost += j.first - peer.cursor
            peer.cursor = j.first
            peer.lag_notice = lost if peer.lag_notice is None else (peer.lag_notice[0], lost[1])
        if peer.lag_notice is not None:
            first, last = peer.lag_notice
            peer.lag_notice = None
            gap = p.JournalGap(first=first, last=last, t_mono=p.now(), seq=next(self._seq))
            return p.encode(gap)
        me = _source(peer)
        for entry in j.entries(peer.cursor):
            peer.cursor = entry.rseq + 1
            if entry.topic in peer.topics and entry.source != me:
                self.counters.frames_forwarded += 1
                return p.encode(p.Journaled(rseq=entry.rseq, frame=entry.frame))
        return None

    def _status_frame(self, peer: _Peer, alive: bool) -> bytes:
        msg = p.PeerStatus(
            peer_id=peer.peer_id,
            role=peer.role,  # type: ignore[arg-type]
            name=peer.name,
            alive=alive,
            t_mono=p.now(),
            seq=next(self._seq),
        )
        return p.encode(msg)

    def _announce(self, peer: _Peer, alive: bool) -> None:
        self._forward(p.PeerStatus.TOPIC, self._status_frame(peer, alive), peer.peer_id)

    async def _watchdog(self, peer: _Peer) -> None:
        """Send heartbeats to ``peer``; close its connection when it falls silent, or, for a
        journal subscriber, when it lags behind by more than the settings allow."""
        s = self._settings
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(s.heartbeat_s)
            reason = ""
            if loop.time() - peer.last_rx > peer.timeout_s:
                reason = "heartbeat timeout"
                self.counters.peers_timed_out += 1
            elif peer.journal and self.journal.oldest_age(peer.cursor) > s.journal_max_lag_s:
                reason = "journal subscriber too far behind"
                self.counters.journal_dropped_peers += 1
            if reason:
                peer.queue.close()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(2.0):  # a stalled socket must not hold us
                        await peer.ws.close(4000, reason)
                return
            peer.queue.put_control(p.encode(p.Heartbeat(t_mono=p.now(), seq=next(self._seq))))

    # ------------------------------------------------------------ station-wide tasks

    async def _stats(self) -> None:
        while True:
            await asyncio.sleep(1.0)
            self.publish_stats()

    def publish_stats(self) -> None:
        """Publish the counters on ``relay.stats`` now."""
        c = self.counters
        msg = p.RelayStats(
            frames_in=c.frames_in,
            frames_forwarded=c.frames_forwarded,
            frames_rejected=c.frames_rejected,
            frames_dropped=self.dropped(),
            peers=len(self._peers),
            journal_frames=len(self.journal),
            journal_lost=c.journal_lost,
            peers_timed_out=c.peers_timed_out,
            t_mono=p.now(),
            seq=next(self._seq),
        )
        self._forward(p.RelayStats.TOPIC, p.encode(msg))
