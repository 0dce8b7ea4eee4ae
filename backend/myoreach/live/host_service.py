"""The host intent service: EMG chunks from the relay → intents to the relay (asyncio).

Subscribes to ``emg`` and ``robot.state``; the robot state gives the cursor (hence the region
model). Each chunk is checked (:func:`~myoreach.live.emg_source.validate_chunk`), then run
through the :class:`~myoreach.live.host_pipeline.IntentPipeline` in a worker thread (CPU
work leaves the event loop); the decisions are published as
:class:`~myoreach.protocol.Intent` messages whose ``stamps`` carry, per stage, the
monotonic time it finished, starting with ``emg_sent`` (the sensor's stamp of the chunk).

Per-session patient models: given :class:`~myoreach.live.patient_models.PatientPipelines`,
the host takes the patient of each ``session_start`` (its ``patient_id``) and
builds that session's pipeline on the patient's active models, in a worker thread, reusing
models already loaded when the set of model ids is unchanged (so a model the wizard
activated is used from the next session on, without a restart). From the ``session_start``
until the models are in, and for the whole session when they cannot be loaded (no trained
model, a model that does not fit the stream) or the event names no patient, the host emits
no intent (the robot rests) and never the previous patient's; it says so in ``host_status``
messages (:class:`~myoreach.protocol.HostStatus`), repeated when a dashboard joins.
Without ``session_start`` (a station started for one patient) the pipeline given at
construction serves every chunk.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

from myoreach import protocol as p
from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.live.emg_source import ChunkError, validate_chunk
from myoreach.live.host_pipeline import IntentPipeline
from myoreach.live.peer import Peer

if TYPE_CHECKING:
    from myoreach.live.patient_models import PatientPipelines, PreparedSession

SUBSCRIPTIONS: tuple[str, ...] = ("emg", "robot.state", "session.event", "presence")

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
    sessions: int = 0
    """``session_start`` events that named a patient."""
    model_loads: int = 0
    """Sessions whose models were read from the registry's artifacts."""
    model_reuses: int = 0
    """Sessions that reused models already loaded (same patient, same model ids)."""
    model_errors: int = 0
    """Sessions without usable models (no intents for them)."""
    chunks_without_model: int = 0
    """Valid chunks consumed while no model served the session (rest)."""
    intents_dropped: int = 0
    """Decisions of a pipeline replaced by a newer session while they were computed."""


class HostService:
    """Runs the session's pipeline on the chunks arriving at ``peer``.

    Args:
        peer: a peer with role ``host`` subscribed to :data:`SUBSCRIPTIONS`.
        pipeline: the pipeline serving chunks before any ``session_start`` (``None``: none,
            rest until a session's models are loaded).
        expected_fs: rate the pipeline runs at [Hz].
        patients: per-session pipelines of each ``session_start``'s patient; ``None`` keeps
            ``pipeline`` for every session (see the module docstring).
        patient_id: the patient of ``pipeline`` (reported in the status).
        n_channels: channels of the stream.
    """

    def __init__(
        self,
        peer: Peer,
        pipeline: IntentPipeline | None = None,
        expected_fs: float = EMG_FS,
        *,
        patients: PatientPipelines | None = None,
        patient_id: int | None = None,
        n_channels: int = N_CHANNELS,
    ) -> None:
        self.peer = peer
        self.pipeline = pipeline
        self.expected_fs = expected_fs
        self.patients = patients
        self.patient_id = patient_id if pipeline is not None else None
        self.n_channels = pipeline.n_channels if pipeline is not None else n_channels
        self.session_id = -1
        self.status: p.HostStatus | None = None
        self.counters = HostCounters()
        self._next_index: int | None = None
        self._cursor: tuple[float, float] | None = None
        self._generation = 0
        self._loading: asyncio.Task[None] | None = None

    async def run(self) -> None:
        """Serve until cancelled."""
        try:
            while True:
                msg = await self.peer.recv()
                if isinstance(msg, p.RobotState):
                    self._cursor = (msg.x, msg.y)
                    if self.pipeline is not None:
                        self.pipeline.set_cursor(self._cursor)
                elif isinstance(msg, p.EmgChunk):
                    await self.handle_chunk(msg)
                elif isinstance(msg, p.SessionStart | p.SessionEnd):
                    self._session_event(msg)
                elif isinstance(msg, p.PeerStatus) and msg.alive and msg.role == "dashboard":
                    self._repeat_status()
        finally:
            if self._loading is not None:
                self._loading.cancel()

    def _repeat_status(self) -> None:
        """A dashboard (re)joined: tell it the current status too."""
        if self.status is not None:
            self.publish_status(self.status)

    def _session_event(self, msg: p.SessionStart | p.SessionEnd) -> None:
        if isinstance(msg, p.SessionStart):
            if self.patients is not None:
                self.start_session(msg.session_id, msg.patient_id)
        else:
            self.peer.publish(p.PeerStats(session_id=msg.session_id, role="host",
                                          counters=asdict(self.counters)))  # fmt: skip

    def start_session(self, session_id: int, patient_id: int | None) -> None:
        """Stop classifying at once and load ``patient_id``'s models for ``session_id`` in
        the background (a newer session supersedes a load still running)."""
        assert self.patients is not None
        self._generation += 1
        self.pipeline = None  # rest: never the previous patient's intents
        self.patient_id = None
        self.session_id = session_id
        if self._loading is not None:
            self._loading.cancel()
            self._loading = None
        if patient_id is None:
            self.counters.model_errors += 1
            self.publish_status(p.HostStatus(
                state="error", patient_id=None,
                message=f"session {session_id} names no patient: no intents (the arm rests)",
            ))  # fmt: skip
            return
        self.counters.sessions += 1
        self.publish_status(p.HostStatus(
            state="loading", patient_id=patient_id,
            message=f"loading patient {patient_id}'s models (the arm rests until then)",
        ))  # fmt: skip
        self._loading = asyncio.create_task(
            self._load(self._generation, session_id, patient_id), name="host-load-models"
        )

    async def _load(self, generation: int, session_id: int, patient_id: int) -> None:
        assert self.patients is not None
        try:
            prepared = await asyncio.to_thread(self.patients.prepare, patient_id)
        except Exception as exc:  # any failing load (registry, artifact, stream) is reported
            if generation == self._generation:  # and the host keeps serving the station
                self.counters.model_errors += 1
                self.counters.last_error = str(exc)
                self.publish_status(p.HostStatus(
                    state="error", patient_id=patient_id,
                    message=f"session {session_id}, patient {patient_id}: cannot use the "
                    f"patient's models: {exc}. No intents (the arm rests).",
                ))  # fmt: skip
            return
        if generation != self._generation:
            return  # a newer session_start came in meanwhile
        self.install(prepared, patient_id)

    def install(self, prepared: PreparedSession, patient_id: int) -> None:
        """Serve from now on with ``prepared``'s pipeline (of ``patient_id``) and say so."""
        c = self.counters
        if prepared.reused:
            c.model_reuses += 1
        else:
            c.model_loads += 1
        if self._cursor is not None:
            prepared.pipeline.set_cursor(self._cursor)
        self.pipeline = prepared.pipeline
        self.patient_id = patient_id
        ids = prepared.models.model_ids
        self.publish_status(p.HostStatus(
            state="ready", patient_id=patient_id,
            message=f"patient {patient_id}'s models: "
            + ", ".join(f"{r} {ids[r]}" for r in sorted(ids)),
            models=ids, notes=prepared.models.notes,
        ))  # fmt: skip

    def publish_status(self, status: p.HostStatus) -> None:
        """Publish ``status`` (for the current session)."""
        status.session_id = self.session_id
        status.message = status.message[:2000]  # the protocol's bound on a text line
        status.notes = [n[:2000] for n in status.notes[:16]]
        self.status = status
        self.peer.publish(status)

    async def handle_chunk(self, msg: p.EmgChunk) -> None:
        """Check, classify and publish the intents of one chunk (refused chunks are counted)."""
        t_rx = time.monotonic()
        c = self.counters
        try:
            samples = validate_chunk(
                msg.samples(),
                msg.fs,
                expected_fs=self.expected_fs,
                n_channels=self.n_channels,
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
        c.chunks += 1
        c.samples += samples.shape[0]
        pipeline = self.pipeline
        if pipeline is None:
            c.chunks_without_model += 1
            return
        decisions = await asyncio.to_thread(pipeline.process, samples, t_rx)
        if pipeline is not self.pipeline:  # a new session began meanwhile: not its intents
            c.intents_dropped += len(decisions)
            return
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
