"""Per-subscriber outbound queues of the relay: bounded, one policy per subscriber.

- ``latest``: one slot per topic; a new frame replaces the unsent one (display streams).
- ``drop_oldest``: bounded FIFO; when full the oldest frame is dropped and counted.
- ``lossless``: bounded FIFO; when full :meth:`OutboundQueue.put` waits (backpressure on the
  publisher) until the subscriber has taken a frame (the recorder).

Control frames (welcome, heartbeats, error replies) go ahead of data in a small queue of their
own and are never held back by backpressure.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict, deque
from typing import Final, Literal

QueuePolicy = Literal["latest", "drop_oldest", "lossless"]

#: Default policy of each role.
ROLE_POLICY: Final[dict[str, QueuePolicy]] = {
    "dashboard": "drop_oldest",
    "api": "drop_oldest",
    "recorder": "lossless",
    "sensor": "drop_oldest",
    "host": "drop_oldest",
    "robot": "drop_oldest",
}

#: Streams a display only needs the newest message of.
DISPLAY_TOPICS: Final[tuple[str, ...]] = ("robot.state", "emg", "intent", "relay.stats")

#: Per-topic exceptions to the role's policy: displays keep the latest of each stream (but
#: every event and presence notice); the host needs every EMG sample but only the latest
#: cursor position.
TOPIC_POLICY: Final[dict[str, dict[str, QueuePolicy]]] = {
    "dashboard": dict.fromkeys(DISPLAY_TOPICS, "latest"),
    "api": dict.fromkeys(DISPLAY_TOPICS, "latest"),
    "host": {"emg": "lossless", "robot.state": "latest"},
    "sensor": {"robot.state": "latest", "patient.manual": "latest"},
}

_CONTROL_MAX: Final[int] = 64


class QueueClosedError(RuntimeError):
    """The subscriber is gone; nothing more will be taken from its queue."""


class OutboundQueue:
    """Frames waiting to be sent to one subscriber (single consumer, many producers).

    Args:
        policy: see the module docstring.
        maxsize: frames held by ``drop_oldest`` and ``lossless`` queues.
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
        self.policy: QueuePolicy = policy
        self.topic_policy: dict[str, QueuePolicy] = dict(topic_policy or {})
        self.maxsize = maxsize
        self.dropped = 0
        self._control: deque[bytes] = deque(maxlen=_CONTROL_MAX)
        self._fifo: deque[bytes] = deque()
        self._latest: OrderedDict[str, bytes] = OrderedDict()
        self._cond = asyncio.Condition()
        self._closed = False

    def __len__(self) -> int:
        return len(self._control) + len(self._fifo) + len(self._latest)

    async def put(self, topic: str, frame: bytes) -> None:
        """Queue a data frame of ``topic`` according to the policy.

        Raises:
            QueueClosedError: the queue was closed (also while waiting for space).
        """
        async with self._cond:
            if self._closed:
                raise QueueClosedError("subscriber gone")
            policy = self.topic_policy.get(topic, self.policy)
            if policy == "latest":
                if self._latest.pop(topic, None) is not None:
                    self.dropped += 1
                self._latest[topic] = frame
            elif policy == "drop_oldest":
                if len(self._fifo) >= self.maxsize:
                    self._fifo.popleft()
                    self.dropped += 1
                self._fifo.append(frame)
            else:
                await self._cond.wait_for(lambda: self._closed or len(self._fifo) < self.maxsize)
                if self._closed:
                    raise QueueClosedError("subscriber gone")
                self._fifo.append(frame)
            self._cond.notify_all()

    async def put_control(self, frame: bytes) -> None:
        """Queue a control frame; it is sent before any queued data."""
        async with self._cond:
            if self._closed:
                return
            self._control.append(frame)
            self._cond.notify_all()

    async def get(self) -> bytes:
        """Next frame to send, waiting until there is one.

        Raises:
            QueueClosedError: the queue was closed.
        """
        async with self._cond:
            await self._cond.wait_for(lambda: self._closed or len(self) > 0)
            if self._closed:
                raise QueueClosedError("subscriber gone")
            if self._control:
                frame = self._control.popleft()
            elif self._fifo:
                frame = self._fifo.popleft()
            else:
                _, frame = self._latest.popitem(last=False)
            self._cond.notify_all()
            return frame

    async def close(self) -> None:
        """Close the queue, releasing producers waiting for space."""
        async with self._cond:
            self._closed = True
            self._cond.notify_all()
