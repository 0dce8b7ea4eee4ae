"""The sensor side: read an :class:`~myoreach.live.emg_source.EmgSource`, publish chunks."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from myoreach import protocol as p
from myoreach.live.emg_source import ChunkError, EmgSource
from myoreach.live.peer import Peer

#: Sources that produce samples on demand (paced here), unlike LSL (paced by its outlet).
_GENERATED = frozenset({"replay", "virtual"})


async def stream_source(
    source: EmgSource,
    peer: Peer,
    *,
    chunk_samples: int = 50,
    realtime: bool = True,
    max_samples: int | None = None,
    read_timeout: float = 0.2,
    on_sent: Callable[[int], None] | None = None,
    on_refused: Callable[[ChunkError], None] | None = None,
) -> int:
    """Publish ``source`` on the ``emg`` topic until it is exhausted; return samples sent.

    Blocking reads (LSL) run in a worker thread, off the event loop. With ``realtime``, a
    source that is not paced by itself (file replay) is paced to its rate: chunk ``k`` leaves
    no earlier than its last sample's time after the start. The virtual patient is paced
    the same way.

    Args:
        source: the EMG source.
        peer: a connected (or connecting) peer with role ``sensor``.
        chunk_samples: samples per chunk (50 = 25 ms at 2 kHz, the classifier's increment).
        realtime: pace a replay to its sampling rate.
        max_samples: stop after this many samples (``None`` = until exhausted).
        read_timeout: longest wait for one read [s].
        on_sent: called with the sample count of every chunk published.
        on_refused: called with the error of a chunk the source refused (NaN/inf samples),
            which is skipped (its samples are a gap downstream); without it the error is
            raised.
    """
    sent = 0
    t0 = time.monotonic()
    generated = source.name in _GENERATED
    paced = realtime and generated
    while not source.exhausted and (max_samples is None or sent < max_samples):
        want = chunk_samples if max_samples is None else min(chunk_samples, max_samples - sent)
        try:
            if generated:
                chunk = source.read(want, 0.0)
            else:
                chunk = await asyncio.to_thread(source.read, want, read_timeout)
        except ChunkError as exc:
            if on_refused is None:
                raise
            on_refused(exc)
            continue
        if chunk is None:
            continue
        if paced:
            delay = t0 + (chunk.first_index + chunk.n_samples) / chunk.fs - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
        peer.publish(
            p.EmgChunk.from_array(
                chunk.samples,
                source=source.name,
                fs=chunk.fs,
                first_index=chunk.first_index,
                t_first=chunk.t_first,
            )
        )
        sent += chunk.n_samples
        if on_sent is not None:
            on_sent(chunk.n_samples)
        if not paced:
            await asyncio.sleep(0)
    return sent
