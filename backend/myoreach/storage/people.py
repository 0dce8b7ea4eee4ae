"""Tables of people: clinician accounts, patients, their clinical scores and consents."""

from __future__ import annotations

from datetime import date, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from myoreach.storage.base import Base, CreatedAtMixin, IdMixin

USER_ROLES: tuple[str, ...] = ("clinician", "admin")
SEXES: tuple[str, ...] = ("female", "male", "other", "unknown")
SIDES: tuple[str, ...] = ("left", "right", "both", "none")


def _in(column: str, values: tuple[str, ...]) -> str:
    quoted = ", ".join(f"'{v}'" for v in values)
    return f"{column} IN ({quoted})"


class User(IdMixin, CreatedAtMixin, Base):
    """A clinician or admin account. ``password_hash`` is an argon2 hash, never the password.

    ``token_version`` is written into every access token issued to the account; raising it
    (log-out, password change, deactivation, role change) revokes them all at once.
    """

    __tablename__ = "users"
    __table_args__ = (CheckConstraint(_in("role", USER_ROLES), name="role"),)

    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[str] = mapped_column(String(16), default="clinician")
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    token_version: Mapped[int] = mapped_column(Integer, default=0, server_default=text("0"))


class LoginFailure(Base):
    """Consecutive failed log-ins of one account (the user name typed, known or not), shared
    by every process that checks passwords (the API and the dashboard), so that they hold
    one budget and one lock-out. A successful log-in deletes the row.

    ``last_at`` is the wall time of the last failure [s since the epoch]."""

    __tablename__ = "login_failures"

    account: Mapped[str] = mapped_column(String(128), primary_key=True)
    count: Mapped[int] = mapped_column(Integer, default=0)
    last_at: Mapped[float] = mapped_column(Float, default=0.0)


class PatientClinician(CreatedAtMixin, Base):
    """A clinician on a patient's care team: who may see, change, export and run sessions
    for the patient (admins see every patient). ``assigned_by`` is the account name of whoever
    assigned them (the creator of a patient is assigned at creation)."""

    __tablename__ = "patient_clinicians"

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), primary_key=True
    )
    user_id: Mapped[int] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), primary_key=True, index=True
    )
    assigned_by: Mapped[str] = mapped_column(String(64), default="")


class Patient(IdMixin, CreatedAtMixin, Base):
    """A patient, known only by a pseudonymous code (no names in the database).

    Demographics follow the paper's Table 2: age [years], height [cm], weight [kg].
    ``archived_at`` (UTC) and ``archived_by`` (account name): an archived patient (treatment
    over, moved away) keeps every record but is listed only on request and gets no new
    session or plan until restored.
    """

    __tablename__ = "patients"
    __table_args__ = (
        CheckConstraint(_in("sex", SEXES), name="sex"),
        CheckConstraint(_in("affected_side", SIDES), name="affected_side"),
        CheckConstraint("age IS NULL OR (age >= 0 AND age <= 150)", name="age"),
        CheckConstraint("height_cm IS NULL OR height_cm > 0", name="height_cm"),
        CheckConstraint("weight_kg IS NULL OR weight_kg > 0", name="weight_kg"),
    )

    code: Mapped[str] = mapped_column(String(64), unique=True)
    age: Mapped[int | None] = mapped_column(Integer)
    sex: Mapped[str] = mapped_column(String(16), default="unknown")
    height_cm: Mapped[float | None] = mapped_column(Float)
    weight_kg: Mapped[float | None] = mapped_column(Float)
    affected_side: Mapped[str] = mapped_column(String(16), default="none")
    diagnosis: Mapped[str] = mapped_column(String(255), default="")
    notes: Mapped[str] = mapped_column(Text, default="")
    archived_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    archived_by: Mapped[str] = mapped_column(String(64), default="", server_default=text("''"))

    scores: Mapped[list[ClinicalScore]] = relationship(
        back_populates="patient", cascade="all, delete-orphan", order_by="ClinicalScore.date"
    )


class ClinicalScore(IdMixin, CreatedAtMixin, Base):
    """One clinical assessment of a patient, e.g. Fugl-Meyer upper extremity ("FMA-UE")."""

    __tablename__ = "clinical_scores"

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    instrument: Mapped[str] = mapped_column(String(64))
    value: Mapped[float] = mapped_column(Float)
    date: Mapped[date] = mapped_column(Date)

    patient: Mapped[Patient] = relationship(back_populates="scores")


CONSENT_SCOPES: tuple[str, ...] = ("treatment", "data_export", "research")


class Consent(IdMixin, CreatedAtMixin, Base):
    """A patient's informed consent as the clinic recorded it: the day it was given, what it
    covers (``scopes``: ``treatment`` — robot sessions; ``data_export`` — the session data
    leaving the station; ``research`` — use in studies), who recorded it and a note (where
    the signed form is). A withdrawal keeps the row and sets ``withdrawn_on`` / ``withdrawn_by``.
    """

    __tablename__ = "consents"
    __table_args__ = (
        CheckConstraint("withdrawn_on IS NULL OR withdrawn_on >= given_on", name="dates"),
    )

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    given_on: Mapped[date] = mapped_column(Date)
    scopes: Mapped[list[Any]] = mapped_column(JSON, default=list)
    note: Mapped[str] = mapped_column(Text, default="")
    recorded_by: Mapped[str] = mapped_column(String(64), default="")
    withdrawn_on: Mapped[date | None] = mapped_column(Date)
    withdrawn_by: Mapped[str] = mapped_column(String(64), default="", server_default=text("''"))
