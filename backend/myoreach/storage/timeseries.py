"""Time-series tables of a session: robot state, intents, events and raw EMG chunks.

Times ``t`` and ``t0`` are seconds [s] since the session start (the station's monotonic
clock). Positions [m], velocities [m/s], forces [N], all in the robot base frame.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    SmallInteger,
    String,
)
from sqlalchemy.orm import Mapped, mapped_column

from myoreach.storage.base import Base, BigIntPK, utcnow


class RobotSample(Base):
    """One robot state sample: end-effector position, velocity, force, intent, safety state."""

    __tablename__ = "robot_samples"
    __table_args__ = (Index("ix_robot_samples_session_id_t", "session_id", "t"),)

    id: Mapped[int] = mapped_column(BigIntPK, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    t: Mapped[float] = mapped_column(Float)
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    vx: Mapped[float] = mapped_column(Float, default=0.0)
    vy: Mapped[float] = mapped_column(Float, default=0.0)
    fx: Mapped[float] = mapped_column(Float, default=0.0)
    fy: Mapped[float] = mapped_column(Float, default=0.0)
    intent: Mapped[int] = mapped_column(SmallInteger, default=0)
    safety_state: Mapped[str] = mapped_column(String(32), default="ok")


class IntentRow(Base):
    """One classified intent: class 0..8, class probabilities (list of 9 floats or None),
    intensity (normalised, >= 0), and whether the robot applied it.
    """

    __tablename__ = "intents"
    __table_args__ = (
        Index("ix_intents_session_id_t", "session_id", "t"),
        CheckConstraint("intent_class >= 0 AND intent_class <= 8", name="intent_class"),
    )

    id: Mapped[int] = mapped_column(BigIntPK, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    t: Mapped[float] = mapped_column(Float)
    intent_class: Mapped[int] = mapped_column(SmallInteger)
    probabilities: Mapped[list[float] | None] = mapped_column(JSON)
    intensity: Mapped[float] = mapped_column(Float, default=0.0)
    applied: Mapped[bool] = mapped_column(Boolean, default=True)


class SessionEvent(Base):
    """A discrete event of a session (start, stop, e-stop, trial start/end, safety trip...)."""

    __tablename__ = "session_events"
    __table_args__ = (Index("ix_session_events_session_id_t", "session_id", "t"),)

    id: Mapped[int] = mapped_column(BigIntPK, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    t: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(64))
    payload: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class EmgChunk(Base):
    """A contiguous block of raw EMG of a session or of a recording (exactly one owner).

    ``data`` holds ``n_samples × n_channels`` float32 little-endian values [V], row-major
    (sample after sample); ``t0`` is the time of the first sample [s]; ``seq`` orders the
    chunks of one owner from 0. See :mod:`myoreach.storage.emg_chunks`.
    """

    __tablename__ = "emg_chunks"
    __table_args__ = (
        CheckConstraint("(session_id IS NULL) <> (recording_id IS NULL)", name="exactly_one_owner"),
        CheckConstraint("n_samples > 0 AND n_channels > 0 AND fs > 0", name="shape"),
        Index("ix_emg_chunks_session_id_seq", "session_id", "seq", unique=True),
        Index("ix_emg_chunks_recording_id_seq", "recording_id", "seq", unique=True),
    )

    id: Mapped[int] = mapped_column(BigIntPK, primary_key=True)
    session_id: Mapped[int | None] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    recording_id: Mapped[int | None] = mapped_column(
        ForeignKey("recordings.id", ondelete="CASCADE")
    )
    seq: Mapped[int] = mapped_column(Integer)
    t0: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    n_channels: Mapped[int] = mapped_column(SmallInteger)
    fs: Mapped[float] = mapped_column(Float)
    data: Mapped[bytes] = mapped_column(LargeBinary)
