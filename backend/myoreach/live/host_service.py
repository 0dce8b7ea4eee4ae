"""The host intent service: EMG chunks from the relay → intents to the relay (asyncio).

Subscribes to ``emg`` and ``robot.state``; the robot state gives the cursor (hence the region
model). Each chunk is checked (:func:`~myoreach.live.emg_source.validate_chunk`), then run
through the :class:`~myoreach.live.host_pipeline.IntentPipeline` in a worker thread (CPU
work leaves the event loop); the decisions are published as
:class:`~myoreach.live.protocol.Intent` messages whose ``stamps`` carry, per stage, the
monotonic time it finished, starting with ``emg_sent`` (the sensor's stamp of the chunk).
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import asdict, dataclass, field

from myoreach.channels import EMG_FS
from myoreach.live import protocol as p
from myoreach.live.emg_source import ChunkError, validate_chunk
from myoreach.live.host_pipeline import IntentPipeline
from myoreach.live.peer import Peer

SUBSCRIPTIONS: tuple[str, ...] = ("emg", "robot.state", "session.event")

#: Stamps of an intent, in pipeline order.
STAGES: tuple[str, ...] = (
    "emg_sent",
    "received",
    "preprocessed",
    "windowed",
    "classified",
    "postprocessed",
    "published",
)


@dataclass
class HostCounters:
    """What the host did so far."""

    chunks: int = 0
    samples: int = 0
    chunks_refused: int = 0
    gaps: int = 0
    intents: int = 0
    last_error: str = ""
    refused_reasons: list[str] = field(default_factory=list)


class HostService:
    """Runs one pipeline on the chunks arriving at ``peer``.

    Args:
        peer: a peer with role ``host`` subscribed to :data:`SUBSCRIPTIONS`.
        pipeline: the intent pipeline of this patient.
        expected_fs: rate the pipeline runs at [Hz].
    """

    def __init__(self, peer: Peer, pipeline: IntentPipeline, expected_fs: float = EMG_FS) -> None:
        self.peer = peer
        self.pipeline = pipeline
        self.expected_fs = expected_fs
        self.counters = HostCounters()
        self._next_index: int | None = None

    async def run(self) -> None:
        """Serve until cancelled."""
        while True:
            msg = await self.peer.recv()
            if isinstance(msg, p.RobotState):
                self.pipeline.set_cursor((msg.x, msg.y))
            elif isinstance(msg, p.EmgChunk):
                await self.handle_chunk(msg)
            elif isinstance(msg, p.SessionEvent) and msg.kind == "session_end":
                detail = json.dumps(asdict(self.counters))
                self.peer.publish(p.SessionEvent(session_id=msg.session_id, kind="host_stats",
                                                 detail=detail))  # fmt: skip

    async def handle_chunk(self, msg: p.EmgChunk) -> None:
        """Check, classify and publish the intents of one chunk (refused chunks are counted)."""
        t_rx = time.monotonic()
        c = self.counters
        try:
            samples = validate_chunk(
                msg.samples(),
                msg.fs,
                expected_fs=self.expected_fs,
                n_channels=self.pipeline.n_channels,
            )
        except (ChunkError, p.ProtocolError) as exc:
            c.chunks_refused += 1
            c.last_error = str(exc)
            if len(c.refused_reasons) < 32:
                c.refused_reasons.append(str(exc))
            return
        if self._next_index is not None and msg.first_index != self._next_index:
            c.gaps += 1
        self._next_index = msg.first_index + samples.shape[0]
        decisions = await asyncio.to_thread(self.pipeline.process, samples, t_rx)
        c.chunks += 1
        c.samples += samples.shape[0]
        for d in decisions:
            stamps = {"emg_sent": msg.t_mono, **d.stamps, "published": time.monotonic()}
            self.peer.publish(
                p.Intent(
                    cls=d.cls,
                    probabilities=d.probabilities,
                    intensity=d.intensity,
                    window_end_index=d.window_end_index,
                    region=d.region,
                    stamps=stamps,
                )
            )
            c.intents += 1
