"""Tables of training sessions: sessions, their trials and one metrics row per trial."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from myoreach.storage.base import Base, CreatedAtMixin, IdMixin
from myoreach.storage.people import _in

SESSION_MODES: tuple[str, ...] = ("open-loop", "closed-loop")
SESSION_STATUSES: tuple[str, ...] = (
    "planned",
    "running",
    "completed",
    "stopped",
    "interrupted",
    "emergency_stopped",
)
TRIAL_STATUSES: tuple[str, ...] = ("running", "completed", "stopped", "interrupted")


class TrainingSession(IdMixin, CreatedAtMixin, Base):
    """One training session of a patient on a station, following one path in one mode.

    ``path`` names the task path (e.g. ``"circle"``, ``"co-ptp"``, ``"sine1"``, ``"sine2"``);
    ``planned_passes`` is the number of passes over it the session was planned with;
    ``end_reason`` says why it ended as it did (empty for a completed session); ``station``
    holds free station information (station id, relay, software versions); ``plan_id`` the
    treatment plan the session was given under (``None``: outside any plan); ``notes`` the
    clinician's notes on the session (free text); ``assistance`` its path guidance and
    speed settings (:class:`myoreach.tasks.assistance.AssistanceSettings` as a dict;
    ``None``: the paper's, no guidance and speed 1, fixed).
    """

    __tablename__ = "sessions"
    __table_args__ = (
        CheckConstraint(_in("mode", SESSION_MODES), name="mode"),
        CheckConstraint(_in("status", SESSION_STATUSES), name="status"),
    )

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    clinician_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), index=True
    )
    mode: Mapped[str] = mapped_column(String(16))
    path: Mapped[str] = mapped_column(String(64))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    status: Mapped[str] = mapped_column(String(24), default="planned")
    station: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    planned_passes: Mapped[int] = mapped_column(Integer, default=1, server_default=text("1"))
    end_reason: Mapped[str] = mapped_column(String(255), default="", server_default=text("''"))
    plan_id: Mapped[int | None] = mapped_column(
        ForeignKey("treatment_plans.id", ondelete="SET NULL"), index=True
    )
    notes: Mapped[str] = mapped_column(Text, default="", server_default=text("''"))
    assistance: Mapped[dict[str, Any] | None] = mapped_column(JSON)

    trials: Mapped[list[Trial]] = relationship(
        back_populates="session", cascade="all, delete-orphan", order_by="Trial.index"
    )


class Trial(IdMixin, Base):
    """One pass over the path within a session; ``index`` counts from 0.

    ``t_start`` and ``t_end`` are the pass's start and end in seconds since the session start
    (the time base of the session's time series; ``None`` for rows stored before they were
    kept); ``end_reason`` says why it ended as it did (``timeout``, ``stopped by dr_ada``...);
    ``guidance`` and ``speed`` the pass's path guidance (0..1) and speed factor (``None``:
    stored before they were kept, the paper's 0 and 1); ``assistance_note`` why they changed
    from the previous pass (assist-as-needed), or empty.
    """

    __tablename__ = "trials"
    __table_args__ = (
        CheckConstraint(_in("status", TRIAL_STATUSES), name="status"),
        Index("ix_trials_session_id_trial_index", "session_id", "trial_index", unique=True),
    )

    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column("trial_index", Integer)
    path: Mapped[str] = mapped_column(String(64))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    status: Mapped[str] = mapped_column(String(16), default="running")
    t_start: Mapped[float | None] = mapped_column(Float)
    t_end: Mapped[float | None] = mapped_column(Float)
    end_reason: Mapped[str] = mapped_column(String(255), default="", server_default=text("''"))
    guidance: Mapped[float | None] = mapped_column(Float)
    speed: Mapped[float | None] = mapped_column(Float)
    assistance_note: Mapped[str] = mapped_column(
        String(255), default="", server_default=text("''")
    )

    session: Mapped[TrainingSession] = relationship(back_populates="trials")
    metrics: Mapped[TrialMetrics | None] = relationship(
        back_populates="trial", cascade="all, delete-orphan", uselist=False
    )


class TrialMetrics(IdMixin, Base):
    """The movement metrics of one trial (paper Eq. 16-19 plus SPARC).

    Speeds in [m/s], ``movement_time`` in [s]; smoothness, range deviation and normalised path
    length are dimensionless; ``classifier_accuracy`` in [0, 1] or None when no cue was known.
    """

    __tablename__ = "trial_metrics"

    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), unique=True)
    smoothness: Mapped[float] = mapped_column(Float)
    range_deviation: Mapped[float] = mapped_column(Float)
    normalized_path_length: Mapped[float] = mapped_column(Float)
    sparc: Mapped[float] = mapped_column(Float)
    n_speed_peaks: Mapped[int] = mapped_column(Integer)
    movement_time: Mapped[float] = mapped_column(Float)
    mean_speed: Mapped[float] = mapped_column(Float)
    max_speed: Mapped[float] = mapped_column(Float)
    classifier_accuracy: Mapped[float | None] = mapped_column(Float)
    extra: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)

    trial: Mapped[Trial] = relationship(back_populates="metrics")
