"""Tables of patient assets: MVC calibrations, recordings and the classifier model registry."""

from __future__ import annotations

from datetime import date
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Date,
    Float,
    ForeignKey,
    Integer,
    String,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column

from myoreach.storage.base import Base, CreatedAtMixin, IdMixin


class Calibration(IdMixin, CreatedAtMixin, Base):
    """Maximum voluntary contraction of each channel of one patient.

    ``mvc`` is a list of n_channels floats [V], in the order of ``channel_names``;
    ``estimated_channels`` names the channels whose MVC was not measured but estimated (the
    wizard's skipped muscles: a lower bound from their co-contraction in the other trials).
    """

    __tablename__ = "calibrations"
    __table_args__ = (CheckConstraint("fs > 0", name="fs_positive"),)

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    mvc: Mapped[list[float]] = mapped_column(JSON)
    channel_names: Mapped[list[str]] = mapped_column(JSON)
    fs: Mapped[float] = mapped_column(Float)
    estimated_channels: Mapped[list[str]] = mapped_column(
        JSON, default=list, server_default=text("'[]'")
    )


class RecordingRow(IdMixin, CreatedAtMixin, Base):
    """A stored EMG recording (protocol, MVC, free). Samples live in ``file_path`` (the project's
    ``.npz`` format) or in ``emg_chunks`` rows owned by this recording.
    """

    __tablename__ = "recordings"
    __table_args__ = (
        CheckConstraint("fs > 0", name="fs_positive"),
        CheckConstraint("n_samples >= 0", name="n_samples"),
        CheckConstraint("region IS NULL OR region IN ('L', 'M', 'R')", name="region"),
    )

    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    kind: Mapped[str] = mapped_column(String(32))
    region: Mapped[str | None] = mapped_column(String(1))
    force_level: Mapped[float | None] = mapped_column(Float)
    date_group: Mapped[int | None] = mapped_column(Integer)
    recorded_on: Mapped[date | None] = mapped_column(Date)
    fs: Mapped[float] = mapped_column(Float)
    channel_names: Mapped[list[str]] = mapped_column(JSON)
    n_samples: Mapped[int] = mapped_column(Integer, default=0)
    file_path: Mapped[str | None] = mapped_column(String(1024))


class ClassifierModel(IdMixin, CreatedAtMixin, Base):
    """A registry row of one trained intent classifier.

    ``patient_id`` None means a population model; ``region`` None means all regions. ``window``
    and ``increment`` are in samples at ``fs`` [Hz] (columns ``window_samples`` and
    ``increment_samples``: WINDOW is reserved in PostgreSQL). ``artifact_path`` points to the
    weights.
    """

    __tablename__ = "classifier_models"
    __table_args__ = (
        CheckConstraint("region IS NULL OR region IN ('L', 'M', 'R')", name="region"),
        CheckConstraint("window_samples > 0 AND increment_samples > 0", name="window"),
    )

    patient_id: Mapped[int | None] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    region: Mapped[str | None] = mapped_column(String(1))
    architecture: Mapped[str] = mapped_column(String(64))
    hyperparameters: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    channel_names: Mapped[list[str]] = mapped_column(JSON)
    fs: Mapped[float] = mapped_column(Float)
    window: Mapped[int] = mapped_column("window_samples", Integer)
    increment: Mapped[int] = mapped_column("increment_samples", Integer)
    preprocessing: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    classes: Mapped[list[Any]] = mapped_column(JSON)
    training_data_hash: Mapped[str] = mapped_column(String(128), default="")
    accuracies: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    artifact_path: Mapped[str] = mapped_column(String(1024))
    active: Mapped[bool] = mapped_column(Boolean, default=False)
