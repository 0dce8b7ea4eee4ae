"""Schemas of the classifier model registry."""

from __future__ import annotations

from typing import Any

from myoreach.api.schemas.common import OutModel, UtcDatetime


class ClassifierModelOut(OutModel):
    """A registered classifier. ``window``/``increment`` in samples at ``fs`` [Hz]."""

    id: int
    patient_id: int | None
    region: str | None
    architecture: str
    hyperparameters: dict[str, Any]
    channel_names: list[str]
    fs: float
    window: int
    increment: int
    preprocessing: dict[str, Any]
    classes: list[Any]
    training_data_hash: str
    accuracies: dict[str, Any]
    active: bool
    created_at: UtcDatetime
