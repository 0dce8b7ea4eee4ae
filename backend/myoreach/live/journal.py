"""The relay's journal: the last frames of the station, numbered, for subscribers that must
lose nothing.

Every frame published on a journaled topic gets the next journal number (``rseq``,
consecutive over all topics of one relay run) and is kept until the journal exceeds
``max_frames`` frames or ``max_bytes`` bytes, oldest first. A journal subscriber (the
recorder) reads from its own cursor at its own pace, so no publisher and no other subscriber
ever waits for it; after a link loss it resumes from the last number it received, and what
the journal no longer holds is reported to it as a gap (:class:`JournalGap`) instead of
vanishing silently.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Final

#: Defaults: about 8 minutes of a station's traffic (EMG, robot state, intents, events).
DEFAULT_MAX_FRAMES: Final[int] = 65_536
DEFAULT_MAX_BYTES: Final[int] = 64 << 20


@dataclass(frozen=True)
class Entry:
    """One journaled frame: its number, topic, frame, when it was added (monotonic [s]) and
    who published it (``role:name``, so a subscriber never gets its own frames back)."""

    rseq: int
    topic: str
    frame: bytes
    t_added: float
    source: str = ""


class Journal:
    """A bounded, numbered ring of frames (single event loop; see the module docstring).

    Args:
        max_frames: most frames held.
        max_bytes: most frame bytes held.
    """

    def __init__(
        self, max_frames: int = DEFAULT_MAX_FRAMES, max_bytes: int = DEFAULT_MAX_BYTES
    ) -> None:
        if max_frames <= 0 or max_bytes <= 0:
            raise ValueError("max_frames and max_bytes must be positive")
        self.max_frames = max_frames
        self.max_bytes = max_bytes
        self._ring: list[Entry | None] = [None] * max_frames
        self.first = 0
        """Number of the oldest frame held (== :attr:`next` when empty)."""
        self.next = 0
        """Number the next frame will get."""
        self.bytes = 0
        self.evicted = 0
        self._listeners: set[Callable[[], None]] = set()

    def __len__(self) -> int:
        return self.next - self.first

    def append(self, topic: str, frame: bytes, source: str = "") -> int:
        """Add a frame published by ``source``; evict the oldest beyond the bounds; wake the
        listeners; its number."""
        rseq = self.next
        slot = rseq % self.max_frames
        if len(self) == self.max_frames:
            self._evict_oldest()
        self._ring[slot] = Entry(rseq, topic, frame, time.monotonic(), source)
        self.next += 1
        self.bytes += len(frame)
        while self.bytes > self.max_bytes and len(self) > 1:
            self._evict_oldest()
        for wake in list(self._listeners):
            wake()
        return rseq

    def _evict_oldest(self) -> None:
        slot = self.first % self.max_frames
        entry = self._ring[slot]
        if entry is not None:
            self.bytes -= len(entry.frame)
        self._ring[slot] = None
        self.first += 1
        self.evicted += 1

    def get(self, rseq: int) -> Entry | None:
        """The frame numbered ``rseq`` if the journal still holds it."""
        if not self.first <= rseq < self.next:
            return None
        return self._ring[rseq % self.max_frames]

    def entries(self, start: int) -> Iterator[Entry]:
        """Frames from number ``start`` (or the oldest held, if later) to the newest; stops
        early if the journal moves past the iterator while the caller awaits."""
        rseq = max(start, self.first)
        while rseq < self.next:
            entry = self.get(rseq)
            if entry is None:  # evicted meanwhile: the caller sees the gap on its next read
                return
            yield entry
            rseq += 1

    def oldest_age(self, start: int) -> float:
        """Age [s] of the oldest frame from ``start`` on that the journal holds (0 if none)."""
        entry = self.get(max(start, self.first))
        return 0.0 if entry is None else time.monotonic() - entry.t_added

    def listen(self, wake: Callable[[], None]) -> None:
        """Call ``wake()`` after every append (until :meth:`unlisten`)."""
        self._listeners.add(wake)

    def unlisten(self, wake: Callable[[], None]) -> None:
        """Stop calling ``wake``."""
        self._listeners.discard(wake)


async def wait_beyond(journal: Journal, event: asyncio.Event, cursor: int) -> None:
    """Wait until the journal holds a frame numbered ``cursor`` or later (``event`` is set by
    a :meth:`Journal.listen` callback)."""
    while journal.next <= cursor:
        event.clear()
        await event.wait()
