"""The station's relay: a WebSocket server forwarding published messages to subscribers.

A peer connects, sends :class:`~myoreach.live.protocol.Hello` (role + station token) as its
first frame and gets a :class:`~myoreach.live.protocol.Welcome`. Afterwards every data
message it sends is validated and forwarded, unchanged, to the peers subscribed to its topic,
each through its own bounded :class:`~myoreach.live.queues.OutboundQueue`. The relay sends
heartbeats every ``heartbeat_s`` and drops a peer silent for ``heartbeat_timeout_s``,
announcing it on the ``presence`` topic. A frame that is malformed, oversized, of another
protocol version or not allowed for the peer's role is answered with an
:class:`~myoreach.live.protocol.ErrorReply` and dropped; the connection stays open. A
connection that fails to authenticate gets an error reply and is closed (code 1008).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import itertools
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Final

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from myoreach.live import protocol as p
from myoreach.live.queues import ROLE_POLICY, TOPIC_POLICY, OutboundQueue, QueueClosedError
from myoreach.live.settings import LiveSettings

#: Topics each role may publish on.
PUBLISH_RIGHTS: Final[dict[str, frozenset[str]]] = {
    "sensor": frozenset({"emg", "session.event"}),
    "host": frozenset({"intent", "session.event"}),
    "robot": frozenset({"robot.state", "session.event"}),
    "dashboard": frozenset({"estop", "session.event", "patient.manual"}),
    "recorder": frozenset({"session.event", "trial.result"}),
    "api": frozenset({"estop", "session.event"}),
}

#: Frames up to this multiple of ``max_frame_bytes`` are read and refused with an error reply;
#: larger ones make the WebSocket layer close the connection (code 1009).
_READ_LIMIT_FACTOR: Final[int] = 4

#: Longest silence timeout a peer may ask for [s].
_MAX_TIMEOUT_S: Final[float] = 10.0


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
    forwarding: bool = False


@dataclass
class RelayCounters:
    """Running totals of the relay (see :class:`~myoreach.live.protocol.RelayStats`)."""

    frames_in: int = 0
    frames_forwarded: int = 0
    frames_rejected: int = 0
    rejected_by_code: dict[str, int] = field(default_factory=dict)


class Relay:
    """The relay of one station.

    Args:
        settings: host, port, token, frame limit, heartbeat interval and timeout.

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
        self._token = token.encode()
        self._peers: dict[int, _Peer] = {}
        self._ids = itertools.count(1)
        self._seq = itertools.count()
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
        """Serve until cancelled; a task group owns the heartbeat and stats tasks."""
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
        if p.PeerStatus.TOPIC in peer.topics:
            for other in list(self._peers.values()):
                await peer.queue.put(p.PeerStatus.TOPIC, self._status_frame(other, alive=True))
        self._peers[peer.peer_id] = peer
        await self._announce(peer, alive=True)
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
            await peer.queue.close()
            await self._announce(peer, alive=False)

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
        if not hmac.compare_digest(msg.token.encode(), self._token):
            await self._refuse(ws, "unauthenticated", "bad station token", msg.seq)
            return None
        peer = _Peer(
            peer_id=next(self._ids),
            role=msg.role,
            name=msg.name,
            ws=ws,
            queue=OutboundQueue(ROLE_POLICY[msg.role], s.queue_size, TOPIC_POLICY.get(msg.role)),
            topics=set(msg.subscribe),
            last_rx=asyncio.get_running_loop().time(),
            timeout_s=min(max(msg.timeout_s, s.heartbeat_timeout_s), _MAX_TIMEOUT_S),
        )
        welcome = p.Welcome(
            peer_id=peer.peer_id,
            heartbeat_s=s.heartbeat_s,
            timeout_s=peer.timeout_s,
            max_frame_bytes=s.max_frame_bytes,
            t_mono=p.now(),
            seq=next(self._seq),
        )
        await peer.queue.put_control(p.encode(welcome))
        return peer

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
            code=code, detail=detail, ref_seq=ref_seq, t_mono=p.now(), seq=next(self._seq)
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
        try:
            async for frame in peer.ws:
                peer.last_rx = loop.time()
                msg = self._check_frame(frame)
                if isinstance(msg, p.ErrorReply):
                    await self._reject(peer, msg)
                    continue
                peer.forwarding = True  # may wait on a lossless subscriber: not silence
                try:
                    await self._dispatch(peer, msg, frame)
                finally:
                    peer.forwarding = False
                    peer.last_rx = loop.time()
        except ConnectionClosed:
            return

    async def _reject(self, peer: _Peer, err: p.ErrorReply) -> None:
        self._count_reject(err.code)
        await peer.queue.put_control(p.encode(err))

    async def _dispatch(self, peer: _Peer, msg: p.Message, frame: str | bytes) -> None:
        if isinstance(msg, p.Heartbeat):
            return
        if isinstance(msg, p.Subscribe):
            peer.topics = set(msg.topics)
            return
        topic = p.topic_of(msg)
        if topic is None or isinstance(msg, p.PeerStatus | p.RelayStats):
            await self._reject(
                peer, self._error("unexpected", f"{type(msg).__name__} not valid here", msg.seq)
            )
            return
        if topic not in PUBLISH_RIGHTS[peer.role]:
            await self._reject(
                peer,
                self._error("forbidden", f"role {peer.role} may not publish {topic}", msg.seq),
            )
            return
        assert isinstance(frame, bytes)
        await self._forward(topic, frame, exclude=peer.peer_id)

    async def _forward(self, topic: str, frame: bytes, exclude: int = -1) -> None:
        for sub in list(self._peers.values()):
            if sub.peer_id == exclude or topic not in sub.topics:
                continue
            try:
                await sub.queue.put(topic, frame)
            except QueueClosedError:
                continue
            self.counters.frames_forwarded += 1

    async def _writer(self, peer: _Peer) -> None:
        try:
            while True:
                frame = await peer.queue.get()
                await peer.ws.send(frame)
        except (QueueClosedError, ConnectionClosed):
            return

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

    async def _announce(self, peer: _Peer, alive: bool) -> None:
        await self._forward(p.PeerStatus.TOPIC, self._status_frame(peer, alive), peer.peer_id)

    async def _watchdog(self, peer: _Peer) -> None:
        """Send heartbeats to ``peer``; close its connection when it falls silent."""
        s = self._settings
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(s.heartbeat_s)
            if not peer.forwarding and loop.time() - peer.last_rx > peer.timeout_s:
                await peer.queue.close()
                await peer.ws.close(4000, "heartbeat timeout")
                return
            await peer.queue.put_control(p.encode(p.Heartbeat(t_mono=p.now(), seq=next(self._seq))))

    # ------------------------------------------------------------ station-wide tasks

    async def _stats(self) -> None:
        while True:
            await asyncio.sleep(1.0)
            await self.publish_stats()

    async def publish_stats(self) -> None:
        """Publish the counters on ``relay.stats`` now."""
        c = self.counters
        msg = p.RelayStats(
            frames_in=c.frames_in,
            frames_forwarded=c.frames_forwarded,
            frames_rejected=c.frames_rejected,
            frames_dropped=self.dropped(),
            peers=len(self._peers),
            t_mono=p.now(),
            seq=next(self._seq),
        )
        await self._forward(p.RelayStats.TOPIC, p.encode(msg))
