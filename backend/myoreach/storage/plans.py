"""Table of treatment plans: the dose a clinician prescribes a patient over a period."""

from __future__ import annotations

from datetime import date
from typing import Any

from sqlalchemy import JSON, CheckConstraint, Date, ForeignKey, Integer, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from myoreach.storage.base import Base, CreatedAtMixin, IdMixin
from myoreach.storage.people import _in
from myoreach.storage.sessions import SESSION_MODES


class TreatmentPlan(IdMixin, CreatedAtMixin, Base):
    """A prescription: ``sessions_per_week`` sessions of ``passes_per_session`` passes in
    ``mode``, over the task ``paths`` in turn, from ``start_date`` to ``end_date`` (both days
    included, UTC dates). ``goal`` is the clinician's free text; ``prescribed_by`` the account
    name of whoever wrote the plan; ``assistance`` the path guidance and speed settings its
    sessions get (:class:`myoreach.tasks.assistance.AssistanceSettings` as a dict; ``None``:
    the paper's). A patient's plans never overlap in dates (the services refuse it), so one
    plan at most covers any day."""

    __tablename__ = "treatment_plans"
    __table_args__ = (
        CheckConstraint(_in("mode", SESSION_MODES), name="mode"),
        CheckConstraint("sessions_per_week >= 1 AND sessions_per_week <= 14", name="dose"),
        CheckConstraint("passes_per_session >= 1 AND passes_per_session <= 20", name="passes"),
        CheckConstraint("end_date >= start_date", name="dates"),
    )

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    mode: Mapped[str] = mapped_column(String(16))
    paths: Mapped[list[Any]] = mapped_column(JSON, default=list)
    sessions_per_week: Mapped[int] = mapped_column(Integer)
    passes_per_session: Mapped[int] = mapped_column(Integer)
    start_date: Mapped[date] = mapped_column(Date)
    end_date: Mapped[date] = mapped_column(Date)
    goal: Mapped[str] = mapped_column(Text, default="")
    prescribed_by: Mapped[str] = mapped_column(String(64), default="")
    assistance: Mapped[dict[str, Any] | None] = mapped_column(JSON)
