"""Schemas of patients and clinical scores (demographics as in the paper's Table 2)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal

from pydantic import Field

from myoreach.api.schemas.common import InModel, OutModel, UtcDatetime
from myoreach.api.schemas.consents import ConsentIn
from myoreach.services.calibrations import CHANNEL_PATTERN, MAX_CHANNELS, MAX_FS_HZ, MAX_MVC_V
from myoreach.services.patients import CODE_PATTERN, LIMITS

Sex = Literal["female", "male", "other", "unknown"]
Side = Literal["left", "right", "both", "none"]


class ScoreIn(InModel):
    """A clinical score, e.g. Fugl-Meyer upper extremity: instrument "FMA-UE", 0..66."""

    instrument: str = Field(min_length=1, max_length=LIMITS.max_instrument, examples=["FMA-UE"])
    value: float = Field(ge=-LIMITS.max_score, le=LIMITS.max_score, allow_inf_nan=False)
    date: dt.date


class ScoreOut(OutModel):
    """A stored clinical score."""

    id: int
    instrument: str
    value: float
    date: dt.date


class PatientBase(InModel):
    """Fields shared by creation and update. Age [years], height [cm], weight [kg]."""

    age: int | None = Field(default=None, ge=LIMITS.age[0], le=LIMITS.age[1])
    sex: Sex = "unknown"
    height_cm: float | None = Field(
        default=None, gt=0, le=LIMITS.max_height_cm, allow_inf_nan=False
    )
    weight_kg: float | None = Field(
        default=None, gt=0, le=LIMITS.max_weight_kg, allow_inf_nan=False
    )
    affected_side: Side = "none"
    diagnosis: str = Field(default="", max_length=LIMITS.max_diagnosis)
    notes: str = Field(default="", max_length=LIMITS.max_notes)


class PatientCreate(PatientBase):
    """A new patient: a pseudonymous code (letters, digits, ``-``, ``_``), never a name."""

    code: str = Field(pattern=CODE_PATTERN, examples=["P001"])
    scores: list[ScoreIn] = Field(default_factory=list, max_length=100)
    consent: ConsentIn | None = Field(
        default=None, description="The consent given at registration (needed before sessions)"
    )


class PatientUpdate(InModel):
    """Partial update: only the given fields change."""

    age: int | None = Field(default=None, ge=LIMITS.age[0], le=LIMITS.age[1])
    sex: Sex | None = None
    height_cm: float | None = Field(
        default=None, gt=0, le=LIMITS.max_height_cm, allow_inf_nan=False
    )
    weight_kg: float | None = Field(
        default=None, gt=0, le=LIMITS.max_weight_kg, allow_inf_nan=False
    )
    affected_side: Side | None = None
    diagnosis: str | None = Field(default=None, max_length=LIMITS.max_diagnosis)
    notes: str | None = Field(default=None, max_length=LIMITS.max_notes)


class PatientOut(OutModel):
    """A patient as the API shows it."""

    id: int
    code: str
    age: int | None
    sex: str
    height_cm: float | None
    weight_kg: float | None
    affected_side: str
    diagnosis: str
    notes: str
    created_at: UtcDatetime
    archived_at: UtcDatetime | None
    archived_by: str
    scores: list[ScoreOut]


#: An MVC reference [V]: finite, positive, at most 10 V (sEMG amplitudes are µV to mV).
MvcVolts = Annotated[float, Field(gt=0.0, le=MAX_MVC_V, allow_inf_nan=False)]
#: A channel (muscle) name.
ChannelName = Annotated[str, Field(pattern=CHANNEL_PATTERN)]


class CalibrationIn(InModel):
    """MVC of each channel [V], in the order of ``channel_names``; ``fs`` [Hz];
    ``estimated_channels``: the channels whose MVC was estimated, not measured (default none)."""

    mvc: list[MvcVolts] = Field(min_length=1, max_length=MAX_CHANNELS)
    channel_names: list[ChannelName] = Field(min_length=1, max_length=MAX_CHANNELS)
    fs: float = Field(gt=0, le=MAX_FS_HZ, allow_inf_nan=False)
    estimated_channels: list[ChannelName] = Field(default_factory=list, max_length=MAX_CHANNELS)


class CalibrationOut(OutModel):
    """A stored calibration."""

    id: int
    patient_id: int
    mvc: list[float]
    channel_names: list[str]
    fs: float
    estimated_channels: list[str]
    created_at: UtcDatetime
