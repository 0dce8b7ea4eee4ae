"""The rows of one session's time series, on one time base, and the gaps in its EMG.

Every time stored for a session is in seconds since the session start (the ``t_mono`` of
its ``session_start``) on CLOCK_MONOTONIC, which every process of the station shares:

- robot samples at the time the state refers to (``RobotState.t_state``);
- intents and events at the time their sender stamped them (``t_mono``);
- EMG chunks on the sample clock: the first chunk is placed by its arrival stamp (its last
  sample at the chunk's ``t_mono``), every later chunk ``(first_index - first) / fs``
  after it, so the samples keep their exact spacing and a gap in the source's sample
  indices is a gap in time.

A gap in the EMG (the source's indices jump ahead, or restart after a sensor restart) is
found here, stored as a ``data_gap`` event with its exact sample range and time, and
returned so the recorder can announce it.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Any

import msgspec
from sqlalchemy.orm import Session, sessionmaker

from myoreach import protocol as p
from myoreach.storage import IntentRow, RobotSample, make_emg_chunk
from myoreach.storage import SessionEvent as SessionEventRow


@dataclass
class RecordingCounters:
    """What one session's recording holds so far."""

    emg_chunks: int = 0
    emg_samples: int = 0
    emg_gaps: int = 0
    emg_samples_missing: int = 0
    robot_samples: int = 0
    intents: int = 0
    events: int = 0
    batches: int = 0
    rows_refused: int = 0
    """Messages that could not become rows (a malformed EMG payload)."""
    duplicates: int = 0
    """EMG chunks received twice (kept once)."""
    emg_first_index: int = -1
    """The source's index of the first stored sample (-1: none yet)."""
    emg_next_index: int = -1
    """The source's index after the last stored sample."""


@dataclass
class _EmgClock:
    """The sample clock of the session's EMG stream."""

    source: str
    fs: float
    first_index: int
    t_first: float
    next_index: int

    def time_of(self, index: int) -> float:
        """Session time [s] of sample ``index``."""
        return self.t_first + (index - self.first_index) / self.fs


def event_payload(msg: p.Message) -> dict[str, Any]:
    """A message's own fields as a JSON-able dict (for the ``session_events`` row)."""
    data = msgspec.to_builtins(msg)
    assert isinstance(data, dict)
    for key in ("type", "v", "seq", "t_mono"):
        data.pop(key, None)
    return data


class SessionRecording:
    """Buffers one session's rows and writes them in batches (one transaction each, in a
    worker thread, off the event loop).

    Args:
        factory: database sessions.
        session_id: the ``sessions`` row.
        t0: the session's time 0 on the monotonic clock [s].
    """

    def __init__(self, factory: sessionmaker[Session], session_id: int, t0: float) -> None:
        self.factory = factory
        self.session_id = session_id
        self.t0 = t0
        self.counters = RecordingCounters()
        self._rows: list[Any] = []
        self._chunk_seq = 0
        self._emg: _EmgClock | None = None
        self._lock = asyncio.Lock()

    def __len__(self) -> int:
        return len(self._rows)

    def session_time(self, t_mono: float) -> float:
        """Session time [s] of a monotonic time [s]."""
        return t_mono - self.t0

    # ------------------------------------------------------------ rows

    def add_emg(self, msg: p.EmgChunk) -> list[p.DataGap]:
        """Buffer one EMG chunk on the session's sample clock; the gaps it reveals."""
        try:
            samples = msg.samples()
        except p.ProtocolError:
            self.counters.rows_refused += 1
            return []
        n = samples.shape[0]
        if n == 0 or msg.t_mono < self.t0:  # empty, or all of it before the session start
            return []
        gaps: list[p.DataGap] = []
        clock = self._emg
        arrival = self.session_time(msg.t_mono) - n / msg.fs
        same_stream = clock is not None and msg.source == clock.source and msg.fs == clock.fs
        if clock is not None and same_stream and msg.first_index < clock.next_index:
            behind = clock.next_index - msg.first_index
            if behind <= 2 * clock.fs:  # a frame sent twice (after a reconnection): keep one
                if behind >= n:
                    self.counters.duplicates += 1
                    return []
                samples = samples[behind:]
                n = samples.shape[0]
                msg = p.EmgChunk(source=msg.source, fs=msg.fs, n_channels=msg.n_channels,
                                 first_index=clock.next_index, t_first=msg.t_first,
                                 data=b"", t_mono=msg.t_mono)  # fmt: skip
        if clock is None:
            clock = self._emg = _EmgClock(msg.source, msg.fs, msg.first_index, arrival,
                                          msg.first_index)  # fmt: skip
        elif (
            msg.source != clock.source
            or msg.fs != clock.fs
            or msg.first_index < clock.next_index
        ):  # another stream, or the source restarted: a new clock from this chunk's arrival
            t_expected = clock.time_of(clock.next_index)
            missing = max(0.0, arrival - t_expected)
            if missing * clock.fs >= 1.0:
                gaps.append(self._gap(-1, round(missing * clock.fs), t_expected, missing))
            clock = self._emg = _EmgClock(msg.source, msg.fs, msg.first_index,
                                          max(arrival, t_expected), msg.first_index)  # fmt: skip
        elif msg.first_index > clock.next_index:
            lost = msg.first_index - clock.next_index
            gaps.append(
                self._gap(clock.next_index, lost, clock.time_of(clock.next_index), lost / clock.fs)
            )
        t_first = clock.time_of(msg.first_index)
        clock.next_index = msg.first_index + n
        if self.counters.emg_first_index < 0:
            self.counters.emg_first_index = msg.first_index
        self.counters.emg_next_index = clock.next_index
        self._rows.append(
            make_emg_chunk(samples, seq=self._chunk_seq, t0=t_first, fs=msg.fs,
                           session_id=self.session_id)
        )
        self._chunk_seq += 1
        c = self.counters
        c.emg_chunks += 1
        c.emg_samples += n
        return gaps

    def _gap(self, first_index: int, n_samples: int, t: float, duration: float) -> p.DataGap:
        gap = p.DataGap(
            session_id=self.session_id, stream="emg", first_index=first_index,
            n_samples=n_samples, t=max(0.0, t), duration_s=max(0.0, duration),
        )  # fmt: skip
        self.counters.emg_gaps += 1
        self.counters.emg_samples_missing += max(0, n_samples)
        self.add_event("data_gap", event_payload(gap), max(0.0, t))
        return gap

    def add_robot(self, msg: p.RobotState) -> float:
        """Buffer one robot state (one that refers to a time before the session start, sent
        before the start reached the robot, is not the session's); its session time [s]."""
        t = self.session_time(msg.t_state if msg.t_state > 0 else msg.t_mono)
        if t < 0:
            return t
        safety = (
            "estop" if msg.estopped
            else "protective_stop" if msg.protective_stop
            else "held" if msg.held
            else "paused" if msg.paused
            else "ok"
        )  # fmt: skip
        self._rows.append(
            RobotSample(
                session_id=self.session_id, t=t, x=msg.x, y=msg.y, vx=msg.vx, vy=msg.vy,
                fx=msg.fx, fy=msg.fy, intent=msg.intent_cls, safety_state=safety,
            )
        )  # fmt: skip
        self.counters.robot_samples += 1
        return t

    def add_intent(self, msg: p.Intent) -> None:
        """Buffer one intent (not one made before the session start)."""
        if msg.t_mono < self.t0:
            return
        self._rows.append(
            IntentRow(
                session_id=self.session_id, t=self.session_time(msg.t_mono),
                intent_class=msg.cls, probabilities=list(msg.probabilities),
                intensity=msg.intensity,
            )
        )  # fmt: skip
        self.counters.intents += 1

    def add_message(self, kind: str, msg: p.Message) -> None:
        """Buffer a session message as an event at its sender's time."""
        self.add_event(kind, event_payload(msg), self.session_time(msg.t_mono))

    def add_event(self, kind: str, payload: dict[str, Any], t: float) -> None:
        """Buffer one event at session time ``t`` [s]."""
        self._rows.append(
            SessionEventRow(session_id=self.session_id, t=t if math.isfinite(t) else 0.0,
                            kind=kind[:64], payload=payload)
        )
        self.counters.events += 1

    # ------------------------------------------------------------ writing

    async def flush(self) -> None:
        """Write the buffered rows now (one transaction, in a worker thread)."""
        async with self._lock:
            rows, self._rows = self._rows, []
            if rows:
                await asyncio.to_thread(self._write, rows)
                self.counters.batches += 1

    def _write(self, rows: list[Any]) -> None:
        with self.factory.begin() as db:
            db.add_all(rows)
