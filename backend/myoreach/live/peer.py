"""A relay peer: connects with a role and the station token, publishes, receives, reconnects.

:class:`Peer` keeps one connection to the relay alive. Its :meth:`Peer.run` (started in the
caller's task group) connects, authenticates, sends heartbeats every ``heartbeat_s`` and
watches the relay's: after ``timeout_s`` of silence the link counts as lost, the connection
is dropped and re-established with backoff. Frames published while the link is down wait in
a bounded outbox (oldest dropped first, counted), so a peer that reconnects resumes where it
was; sequence numbers keep increasing across reconnections.

A ``lossless`` peer (the recorder) reads the relay's journal: each frame arrives wrapped with
its journal number, and after a link loss the peer asks the relay to resend everything after
the last number it received. What the relay no longer holds arrives as a
:class:`~myoreach.protocol.JournalGap` in the inbox, like a message, so the consumer
records the loss; a relay restart (another epoch) is reported the same way.
"""

from __future__ import annotations

import asyncio
import itertools
from collections import deque
from collections.abc import Iterable
from typing import Final

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from myoreach import protocol as p

_BACKOFF_MIN_S: Final[float] = 0.05
_BACKOFF_MAX_S: Final[float] = 1.0
#: Defaults of a peer's heartbeat interval and silence timeout [s] (see LiveSettings).
DEFAULT_HEARTBEAT_S: Final[float] = 0.2
DEFAULT_TIMEOUT_S: Final[float] = 2.0


class PeerAuthError(RuntimeError):
    """The relay refused this peer's hello (bad token or malformed hello); not retried."""


class Peer:
    """One peer of the station.

    Args:
        url: relay URL, ``ws://127.0.0.1:8765``.
        role: the peer's role.
        token: station token.
        name: free-form name shown in presence notices.
        subscribe: topics to receive.
        heartbeat_s: heartbeat interval [s].
        timeout_s: relay silence after which the link is considered lost [s]; also asked
            of the relay as this peer's own silence timeout.
        outbox_size: frames kept while disconnected.
        inbox_size: received messages kept until :meth:`recv` takes them (oldest dropped,
            unless ``lossless``).
        reconnect: re-establish a lost link (else :meth:`run` returns when the link is lost).
        max_frame_bytes: largest frame accepted from the relay [bytes].
        lossless: read the relay's journal and resume after a link loss (see the module
            docstring); a full inbox stops reading instead of dropping.
    """

    def __init__(
        self,
        url: str,
        role: p.Role,
        token: str,
        *,
        name: str = "",
        subscribe: Iterable[str] = (),
        heartbeat_s: float = DEFAULT_HEARTBEAT_S,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        outbox_size: int = 4096,
        inbox_size: int = 4096,
        reconnect: bool = True,
        max_frame_bytes: int = 4 << 20,
        lossless: bool = False,
    ) -> None:
        self.url = url
        self.role: p.Role = role
        self.name = name or role
        self.topics = list(subscribe)
        self.heartbeat_s = heartbeat_s
        self.timeout_s = timeout_s
        self.reconnect = reconnect
        self.lossless = lossless
        self.max_frame_bytes = max_frame_bytes
        self._token = token
        self._seq = itertools.count()
        self._outbox: deque[bytes] = deque(maxlen=outbox_size)
        self._inbox: asyncio.Queue[p.Message] = asyncio.Queue(maxsize=inbox_size)
        self._wake = asyncio.Event()
        self._sent = asyncio.Event()
        self._beat_due = False
        self._connected = asyncio.Event()
        self._ws: ClientConnection | None = None
        self.peer_id = -1
        self.connections = 0
        self.inbox_dropped = 0
        self.outbox_dropped = 0
        self.epoch = ""
        """Epoch of the relay this peer is (or was last) connected to."""
        self.last_rseq = -1
        """Lossless peers: journal number of the last frame received."""
        self.journal_gaps = 0
        """Lossless peers: journal frames reported lost."""
        self.errors: deque[p.ErrorReply] = deque(maxlen=256)
        self.presence: dict[int, p.PeerStatus] = {}

    # ------------------------------------------------------------ public API

    @property
    def connected(self) -> bool:
        """The link to the relay is up."""
        return self._connected.is_set()

    async def wait_connected(self, timeout: float = 5.0) -> None:
        """Wait until the link is up.

        Raises:
            TimeoutError: not connected within ``timeout`` [s].
        """
        async with asyncio.timeout(timeout):
            await self._connected.wait()

    def stamp(self, msg: p.Message) -> p.Message:
        """Give ``msg`` this peer's next sequence number and the current monotonic time."""
        msg.seq = next(self._seq)
        msg.t_mono = p.now()
        return msg

    def publish(self, msg: p.Message) -> None:
        """Stamp and queue ``msg`` for sending (sent as soon as the link is up)."""
        self.publish_frame(p.encode(self.stamp(msg)))

    def publish_frame(self, frame: bytes) -> None:
        """Queue an already-encoded frame (for tests of bad frames and for benchmarks)."""
        if len(self._outbox) == self._outbox.maxlen:
            self.outbox_dropped += 1
        self._outbox.append(frame)
        self._wake.set()

    async def recv(self) -> p.Message:
        """Next received message (data messages, error replies, journal gaps)."""
        return await self._inbox.get()

    def recv_nowait(self) -> p.Message | None:
        """Next received message, or ``None`` if none is waiting."""
        try:
            return self._inbox.get_nowait()
        except asyncio.QueueEmpty:
            return None

    def alive(self, role: str, name: str | None = None) -> bool:
        """Whether a peer of ``role`` (and ``name``, if given) is connected, from
        ``presence`` notices (subscribe it)."""
        return any(
            s.alive and s.role == role and (name is None or s.name == name)
            for s in self.presence.values()
        )

    async def subscribe(self, topics: Iterable[str]) -> None:
        """Replace the subscribed topics (kept across reconnections)."""
        self.topics = list(topics)
        self.publish(p.Subscribe(topics=self.topics))

    async def drain(self, timeout: float = 5.0) -> None:
        """Wait until the outbox is empty (everything handed to the socket).

        Raises:
            TimeoutError: frames still wait after ``timeout`` [s].
        """
        async with asyncio.timeout(timeout):
            while self._outbox:
                self._sent.clear()
                await self._sent.wait()

    # ------------------------------------------------------------ connection loop

    async def run(self) -> None:
        """Keep the link up until cancelled (or until lost, without ``reconnect``).

        Raises:
            PeerAuthError: the relay refused the hello.
        """
        backoff = _BACKOFF_MIN_S
        while True:
            try:
                async with connect(
                    self.url,
                    max_size=self.max_frame_bytes,
                    ping_interval=None,
                    compression=None,
                    close_timeout=0.5,
                    open_timeout=max(2.0, self.timeout_s),
                ) as ws:
                    await self._handshake(ws)
                    backoff = _BACKOFF_MIN_S
                    await self._serve(ws)
            except (OSError, ConnectionClosed, InvalidHandshake, TimeoutError):
                pass
            finally:
                self._connected.clear()
                self._ws = None
            if not self.reconnect:
                return
            await asyncio.sleep(backoff)
            backoff = min(2 * backoff, _BACKOFF_MAX_S)

    async def _handshake(self, ws: ClientConnection) -> None:
        hello = p.Hello(
            role=self.role,
            token=self._token,
            name=self.name,
            subscribe=self.topics,
            timeout_s=self.timeout_s,
            journal=self.lossless,
            resume_epoch=self.epoch if self.lossless else "",
            resume_after=self.last_rseq if self.lossless else -1,
        )
        await ws.send(p.encode(self.stamp(hello)))
        async with asyncio.timeout(max(2.0, 10 * self.timeout_s)):
            frame = await ws.recv()
        msg = p.decode(frame) if isinstance(frame, bytes) else None
        if isinstance(msg, p.ErrorReply):
            self.errors.append(msg)
            raise PeerAuthError(f"relay refused {self.role} peer: {msg.code}: {msg.detail}")
        if not isinstance(msg, p.Welcome):
            raise PeerAuthError(f"expected welcome from relay, got {msg!r}")
        resumed = self.lossless and msg.epoch == self.epoch and self.last_rseq >= 0
        if self.lossless and self.epoch and msg.epoch != self.epoch and self.last_rseq >= 0:
            # the relay restarted: whatever it held for us is gone; say so in the inbox
            await self._deliver(p.JournalGap(first=self.last_rseq + 1, last=self.last_rseq + 1,
                                             reason="epoch", t_mono=p.now()))  # fmt: skip
            self.last_rseq = -1
        if not resumed:
            self.presence = {}  # the relay announces every connected peer to a new link
        self.epoch = msg.epoch
        self.peer_id = msg.peer_id
        self.connections += 1
        self._ws = ws
        self._connected.set()

    async def _serve(self, ws: ClientConnection) -> None:
        async with asyncio.TaskGroup() as tg:
            reader = tg.create_task(self._reader(ws))
            writer = tg.create_task(self._writer(ws))
            beats = tg.create_task(self._heartbeats())
            await asyncio.wait({reader, writer, beats}, return_when=asyncio.FIRST_COMPLETED)
            for t in (reader, writer, beats):
                t.cancel()
        await ws.close()

    async def _reader(self, ws: ClientConnection) -> None:
        while True:
            try:
                async with asyncio.timeout(self.timeout_s):
                    frame = await ws.recv()
            except (TimeoutError, ConnectionClosed):
                return  # relay lost: the run loop reconnects
            if not isinstance(frame, bytes):
                continue
            try:
                msg = p.decode(frame)
                if isinstance(msg, p.Journaled):
                    self.last_rseq = msg.rseq
                    msg = p.decode(msg.frame)
            except p.ProtocolError:
                continue
            if isinstance(msg, p.Heartbeat):
                continue
            if isinstance(msg, p.JournalGap):
                self.journal_gaps += msg.last - msg.first + 1
                self.last_rseq = max(self.last_rseq, msg.last)
            if isinstance(msg, p.ErrorReply):
                self.errors.append(msg)
            if isinstance(msg, p.PeerStatus):
                self.presence[msg.peer_id] = msg
            await self._deliver(msg)

    async def _deliver(self, msg: p.Message) -> None:
        if self.lossless:
            await self._inbox.put(msg)
            return
        if self._inbox.full():
            self._inbox.get_nowait()
            self.inbox_dropped += 1
        self._inbox.put_nowait(msg)

    async def _writer(self, ws: ClientConnection) -> None:
        try:
            await self._write_loop(ws)
        except ConnectionClosed:
            return  # the run loop reconnects

    async def _write_loop(self, ws: ClientConnection) -> None:
        while True:
            if self._beat_due:
                self._beat_due = False
                await ws.send(p.encode(self.stamp(p.Heartbeat())))
            while self._outbox and not self._beat_due:
                frame = self._outbox.popleft()
                try:
                    await ws.send(frame)
                except BaseException:
                    self._outbox.appendleft(frame)  # resent on the next connection
                    raise
            if not self._outbox:
                self._sent.set()
            if not self._beat_due and not self._outbox:
                self._wake.clear()
                await self._wake.wait()

    async def _heartbeats(self) -> None:
        while True:
            await asyncio.sleep(self.heartbeat_s)
            self._beat_due = True
            self._wake.set()
