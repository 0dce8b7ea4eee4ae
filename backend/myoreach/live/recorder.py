"""The recorder: everything a session streams goes to the database as it arrives.

Raw EMG chunks, robot states, intents and session events are buffered and written in
batches (every ``batch_s`` or ``batch_rows``), each batch one transaction in a worker thread
(off the event loop), so a crash of any process loses at most the last unwritten batch of
the recorder and nothing that was committed. At a ``trial_end`` event the trial's metrics
(:func:`myoreach.metrics.compute_metrics`, Eq. 16–19 and more) are computed from the robot
states of the trial, stored and published on ``trial.result``. A station peer (sensor,
host, robot) lost during the session marks it ``interrupted``.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.storage import (
    IntentRow,
    Patient,
    RobotSample,
    TrainingSession,
    Trial,
    TrialMetrics,
    make_emg_chunk,
    utcnow,
)
from myoreach.storage import SessionEvent as SessionEventRow

SUBSCRIPTIONS: Final[tuple[str, ...]] = (
    "emg",
    "intent",
    "robot.state",
    "session.event",
    "presence",
)
#: Roles whose loss interrupts a running session.
STATION_ROLES: Final[frozenset[str]] = frozenset({"sensor", "host", "robot"})


@dataclass
class RecorderCounters:
    """Rows written so far."""

    emg_chunks: int = 0
    emg_samples: int = 0
    robot_samples: int = 0
    intents: int = 0
    events: int = 0
    batches: int = 0
    lost_peers: list[str] = field(default_factory=list)


def create_session(factory: sessionmaker[Session], patient_code: str, mode: str, path: str) -> int:
    """Insert a running training session (and the patient if new); return its id."""
    with factory.begin() as db:
        patient = db.query(Patient).filter_by(code=patient_code).one_or_none()
        if patient is None:
            patient = Patient(code=patient_code, notes="created by myoreach session")
            db.add(patient)
            db.flush()
        row = TrainingSession(
            patient_id=patient.id, mode=mode, path=path, status="running", started_at=utcnow()
        )
        db.add(row)
        db.flush()
        return int(row.id)


def finish_session(factory: sessionmaker[Session], session_id: int, status: str) -> None:
    """Set the final status (``completed``, ``interrupted``...) and end time of a session."""
    with factory.begin() as db:
        row = db.get(TrainingSession, session_id)
        if row is None:
            raise ValueError(f"no session {session_id}")
        row.status = status
        row.ended_at = utcnow()


class Recorder:
    """Records one session from ``peer`` (role ``recorder``, lossless, :data:`SUBSCRIPTIONS`).

    Args:
        peer: the recorder's relay peer.
        factory: SQLAlchemy session factory of the database.
        session_id: the ``sessions`` row to record under.
        path_lookup: path name → :class:`myoreach.tasks.TaskPath` (for the metrics).
        batch_s: longest time a received row waits before it is written [s].
        batch_rows: rows that trigger a write at once.
    """

    def __init__(
        self,
        peer: Peer,
        factory: sessionmaker[Session],
        session_id: int,
        path_lookup: Callable[[str], Any] | None = None,
        batch_s: float = 0.2,
        batch_rows: int = 500,
    ) -> None:
        self.peer = peer
        self.factory = factory
        self.session_id = session_id
        self.batch_s = batch_s
        self.batch_rows = batch_rows
        self.counters = RecorderCounters()
        self.interrupted = False
        self.results: list[p.TrialResult] = []
        self._rows: list[Any] = []
        self._chunk_seq = 0
        self._trial: tuple[int, str, list[tuple[float, float, float]]] | None = None
        self._path_lookup = path_lookup or _default_path_lookup
        self._flush_lock = asyncio.Lock()

    async def run(self) -> None:
        """Record until cancelled; a task group owns the inbox and the periodic writer."""
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._inbox())
                tg.create_task(self._periodic())
        finally:
            await asyncio.shield(self.flush())

    async def _periodic(self) -> None:
        while True:
            await asyncio.sleep(self.batch_s)
            await self.flush()

    async def _inbox(self) -> None:
        while True:
            msg = await self.peer.recv()
            await self.handle(msg)
            if len(self._rows) >= self.batch_rows:
                await self.flush()

    async def handle(self, msg: p.Message) -> None:
        """Turn one message into rows (written at the next flush)."""
        sid = self.session_id
        c = self.counters
        if isinstance(msg, p.EmgChunk):
            self._rows.append(
                make_emg_chunk(
                    msg.samples(), seq=self._chunk_seq, t0=msg.t_first, fs=msg.fs, session_id=sid
                )
            )
            self._chunk_seq += 1
            c.emg_chunks += 1
            c.emg_samples += msg.n_samples
        elif isinstance(msg, p.RobotState):
            self._rows.append(
                RobotSample(
                    session_id=sid, t=msg.t_sim, x=msg.x, y=msg.y, vx=msg.vx, vy=msg.vy,
                    fx=msg.fx, fy=msg.fy, intent=msg.intent_cls,
                    safety_state="estop" if msg.estopped else "ok",
                )
            )  # fmt: skip
            c.robot_samples += 1
            if self._trial is not None:
                self._trial[2].append((msg.t_sim, msg.x, msg.y))
        elif isinstance(msg, p.Intent):
            self._rows.append(
                IntentRow(
                    session_id=sid, t=msg.t_mono, intent_class=msg.cls,
                    probabilities=msg.probabilities, intensity=msg.intensity,
                )
            )  # fmt: skip
            c.intents += 1
        elif isinstance(msg, p.SessionEvent) and msg.session_id == sid:
            self._event(msg.kind, {"detail": msg.detail, "seq": msg.seq})
            if msg.kind == "trial_start":
                self._trial = (int(msg.detail.split(":")[0] or 0), _path_of(msg.detail), [])
            elif msg.kind == "trial_end" and self._trial is not None:
                await self.flush()
                await self._finish_trial(interrupted=msg.detail == "interrupted")
        elif isinstance(msg, p.PeerStatus) and not msg.alive and msg.role in STATION_ROLES:
            c.lost_peers.append(f"{msg.role}:{msg.name}")
            self.interrupted = True
            self._event("peer_lost", {"role": msg.role, "name": msg.name})

    def _event(self, kind: str, payload: dict[str, Any]) -> None:
        self._rows.append(
            SessionEventRow(session_id=self.session_id, t=time.monotonic(), kind=kind,
                            payload=payload)
        )  # fmt: skip
        self.counters.events += 1

    async def flush(self) -> None:
        """Write the buffered rows now (one transaction, in a worker thread)."""
        async with self._flush_lock:
            rows, self._rows = self._rows, []
            if rows:
                await asyncio.to_thread(self._write, rows)
                self.counters.batches += 1

    def _write(self, rows: list[Any]) -> None:
        with self.factory.begin() as db:
            db.add_all(rows)

    async def _finish_trial(self, interrupted: bool = False) -> None:
        assert self._trial is not None
        index, path_name, samples = self._trial
        self._trial = None
        status = "interrupted" if interrupted else "completed"
        result = await asyncio.to_thread(self._store_trial, index, path_name, samples, status)
        if result is not None:
            self.results.append(result)
            self.peer.publish(result)

    def _store_trial(
        self,
        index: int,
        path_name: str,
        samples: list[tuple[float, float, float]],
        status: str = "completed",
    ) -> p.TrialResult | None:
        from myoreach.metrics import compute_metrics

        arr = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
        # keep strictly increasing times (duplicates can come from a restarted robot)
        if arr.shape[0]:
            arr = arr[np.concatenate([[True], np.diff(arr[:, 0]) > 0])]
        with self.factory.begin() as db:
            trial = Trial(session_id=self.session_id, index=index, path=path_name,
                          status=status, ended_at=utcnow())  # fmt: skip
            db.add(trial)
            db.flush()
            if arr.shape[0] < 3:
                trial.status = "interrupted"
                return None
            m = compute_metrics(arr[:, 0], arr[:, 1:], self._path_lookup(path_name))
            db.add(
                TrialMetrics(
                    trial_id=trial.id,
                    smoothness=_finite(m.smoothness),
                    range_deviation=m.range_deviation,
                    normalized_path_length=m.normalized_path_length,
                    sparc=_finite(m.sparc),
                    n_speed_peaks=m.n_speed_peaks,
                    movement_time=m.movement_time,
                    mean_speed=m.mean_speed,
                    max_speed=m.max_speed,
                    extra={"range_error": m.range_error, "duration": m.duration,
                           "trajectory_length": m.trajectory_length,
                           "rms_distance": m.rms_distance, "n_samples": m.n_samples},
                )
            )  # fmt: skip
        metrics = {k: float(v) for k, v in m.as_dict().items() if isinstance(v, int | float)}
        return p.TrialResult(session_id=self.session_id, trial=index, metrics=metrics)


def _finite(v: float) -> float:
    return 0.0 if math.isnan(v) else v


def _path_of(detail: str) -> str:
    """``"<trial>:<path>"`` → path name."""
    return detail.split(":", 1)[1] if ":" in detail else detail


def _default_path_lookup(name: str) -> Any:
    from myoreach.tasks import get_path

    return get_path(name)


class StationRecorder:
    """The recorder of a station that runs many sessions (``myoreach up``).

    Records nothing until a ``session_start`` event names a session; from then on every
    message goes to that session's :class:`Recorder`, until ``session_end`` (or the next
    ``session_start``).
    """

    def __init__(self, peer: Peer, factory: sessionmaker[Session], batch_s: float = 0.2) -> None:
        self.peer = peer
        self.factory = factory
        self.batch_s = batch_s
        self.current: Recorder | None = None
        self.sessions: list[int] = []

    async def run(self) -> None:
        """Record until cancelled."""
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._inbox())
                tg.create_task(self._periodic())
        finally:
            if self.current is not None:
                await asyncio.shield(self.current.flush())

    async def _periodic(self) -> None:
        while True:
            await asyncio.sleep(self.batch_s)
            if self.current is not None:
                await self.current.flush()

    async def _inbox(self) -> None:
        while True:
            msg = await self.peer.recv()
            if isinstance(msg, p.SessionEvent) and msg.kind == "session_start":
                if self.current is not None:
                    await self.current.flush()
                self.current = Recorder(
                    self.peer, self.factory, msg.session_id, batch_s=self.batch_s
                )
                self.sessions.append(msg.session_id)
            if self.current is None:
                continue
            await self.current.handle(msg)
            if len(self.current._rows) >= self.current.batch_rows:
                await self.current.flush()
            if (
                isinstance(msg, p.SessionEvent)
                and msg.kind == "session_end"
                and msg.session_id == self.current.session_id
            ):
                await self.current.flush()
                self.current = None
