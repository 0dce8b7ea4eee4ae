"""Per-subscriber outbound queues of the relay: bounded, never blocking a publisher.

A frame is put without waiting (:meth:`OutboundQueue.put` is synchronous), so one slow
subscriber never delays the frames of another, nor the publisher. Each subscriber's queue
has, in the order frames leave it:

1. control frames (welcome, heartbeats, error replies), at most :data:`_CONTROL_MAX`;
2. urgent frames: the e-stop topic and the commands that stop or hold the arm (the relay
   marks them: e-stop, its reset, a session's stop, pause and resume, a pass's end, a
   move), in order, ahead of any bulk data;
3. bulk data, by the topic's policy:

   - ``latest``: one slot per topic; a new frame replaces the unsent one (display streams).
   - ``drop_oldest``: bounded FIFO; when full the oldest frame is dropped and counted.

Subscribers that must lose nothing (the recorder) do not use a queue: they read the relay's
journal (:mod:`myoreach.live.journal`) at their own pace.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict, deque
from typing import Final, Literal

QueuePolicy = Literal["latest", "drop_oldest"]

#: Default policy of each role.
ROLE_POLICY: Final[dict[str, QueuePolicy]] = {
    "dashboard": "drop_oldest",
    "api": "drop_oldest",
    "recorder": "drop_oldest",
    "sensor": "drop_oldest",
    "host": "drop_oldest",
    "robot": "drop_oldest",
}

#: Streams a display only needs the newest message of.
DISPLAY_TOPICS: Final[tuple[str, ...]] = ("robot.state", "emg", "intent", "relay.stats")

#: Topics whose every frame goes ahead of bulk data for every subscriber.
URGENT_TOPICS: Final[frozenset[str]] = frozenset({"estop"})

#: Per-topic exceptions to the role's policy: displays keep the latest of each stream (but
#: every event and presence notice); the host needs the EMG samples in order but only the
#: latest cursor position.
TOPIC_POLICY: Final[dict[str, dict[str, QueuePolicy]]] = {
    "dashboard": dict.fromkeys(DISPLAY_TOPICS, "latest"),
    "api": dict.fromkeys(DISPLAY_TOPICS, "latest"),
    "host": {"robot.state": "latest"},
    "sensor": {"robot.state": "latest", "patient.manual": "latest"},
}

_CONTROL_MAX: Final[int] = 64


class QueueClosedError(RuntimeError):
    """The subscriber is gone; nothing more will be taken from its queue."""


class OutboundQueue:
    """Frames waiting to be sent to one subscriber (single consumer, many producers, one
    event loop).

    Args:
        policy: policy of the bulk topics (see the module docstring).
        maxsize: frames held by the ``drop_oldest`` FIFO, and by the urgent FIFO.
        topic_policy: topics that follow another policy than ``policy``.
    """

    def __init__(
        self,
        policy: QueuePolicy,
        maxsize: int,
        topic_policy: dict[str, QueuePolicy] | None = None,
    ) -> None:
        if maxsize <= 0:
            raise ValueError(f"maxsize must be positive, got {maxsize}")
        if policy not in ("latest", "drop_oldest"):
            raise ValueError(f"policy must be latest or drop_oldest, got {policy!r}")
        self.policy: QueuePolicy = policy
        self.topic_policy: dict[str, QueuePolicy] = dict(topic_policy or {})
        self.maxsize = maxsize
        self.dropped = 0
        self._control: deque[bytes] = deque(maxlen=_CONTROL_MAX)
        self._urgent: deque[bytes] = deque()
        self._fifo: deque[bytes] = deque()
        self._latest: OrderedDict[str, bytes] = OrderedDict()
        self._ready = asyncio.Event()
        self._closed = False

    def __len__(self) -> int:
        return len(self._control) + len(self._urgent) + len(self._fifo) + len(self._latest)

    @property
    def closed(self) -> bool:
        """The queue was closed."""
        return self._closed

    def put(self, topic: str, frame: bytes, urgent: bool = False) -> None:
        """Queue a data frame of ``topic`` by its policy (``urgent``, or a topic of
        :data:`URGENT_TOPICS`: ahead of bulk data); never waits.

        Raises:
            QueueClosedError: the queue was closed.
        """
        if self._closed:
            raise QueueClosedError("subscriber gone")
        if urgent or topic in URGENT_TOPICS:
            if len(self._urgent) >= self.maxsize:
                self._urgent.popleft()
                self.dropped += 1
            self._urgent.append(frame)
        elif self.topic_policy.get(topic, self.policy) == "latest":
            if self._latest.pop(topic, None) is not None:
                self.dropped += 1
            self._latest[topic] = frame
        else:
            if len(self._fifo) >= self.maxsize:
                self._fifo.popleft()
                self.dropped += 1
            self._fifo.append(frame)
        self._ready.set()

    def put_control(self, frame: bytes) -> None:
        """Queue a control frame; it is sent before any queued data (never waits)."""
        if self._closed:
            return
        self._control.append(frame)
        self._ready.set()

    def get_nowait(self) -> bytes | None:
        """The next frame to send, ``None`` if none is waiting.

        Raises:
            QueueClosedError: the queue was closed.
        """
        if self._closed:
            raise QueueClosedError("subscriber gone")
        if self._control:
            return self._control.popleft()
        if self._urgent:
            return self._urgent.popleft()
        if self._fifo:
            return self._fifo.popleft()
        if self._latest:
            return self._latest.popitem(last=False)[1]
        self._ready.clear()
        return None

    async def wait(self) -> None:
        """Wait until a frame was put (or :meth:`wake` was called) since the last
        :meth:`get_nowait` that found the queue empty."""
        await self._ready.wait()

    def wake(self) -> None:
        """Wake a :meth:`wait` (e.g. the relay's journal has a new frame for this peer)."""
        self._ready.set()

    async def get(self) -> bytes:
        """Next frame to send, waiting until there is one.

        Raises:
            QueueClosedError: the queue was closed.
        """
        while (frame := self.get_nowait()) is None:
            await self._ready.wait()
        return frame

    def close(self) -> None:
        """Close the queue; a waiting :meth:`get` raises :class:`QueueClosedError`."""
        self._closed = True
        self._ready.set()
