"""Schema of a session's (or a treatment plan's) assistance: path guidance and speed, fixed
or adapted from pass to pass (assist-as-needed, :mod:`myoreach.tasks.assistance`)."""

from __future__ import annotations

from pydantic import Field, model_validator

from myoreach.api.schemas.common import InModel, OutModel
from myoreach.tasks.assistance import (
    GUIDANCE_RANGE,
    SPEED_RANGE,
    TARGET_ERROR_RANGE_MM,
    assistance_from,
)

G_LO, G_HI = GUIDANCE_RANGE
S_LO, S_HI = SPEED_RANGE


class AssistanceIn(InModel):
    """Path guidance (0: none, 1: a 400 N/m spring toward the path, at most 4 N) and speed
    factor (1: the paper's 4 N / 6.5 N) of the first pass; ``adaptive``: assist-as-needed
    changes them after every pass from the pass's error, within the limits (the rule:
    docs/tasks_metrics.md). The default is the paper's: no guidance, speed 1, fixed."""

    adaptive: bool = False
    guidance: float = Field(default=0.0, ge=G_LO, le=G_HI, allow_inf_nan=False, examples=[0.5])
    speed: float = Field(default=1.0, ge=S_LO, le=S_HI, allow_inf_nan=False, examples=[1.0])
    guidance_min: float = Field(default=0.0, ge=G_LO, le=G_HI, allow_inf_nan=False)
    guidance_max: float = Field(default=1.0, ge=G_LO, le=G_HI, allow_inf_nan=False)
    speed_min: float = Field(default=0.5, ge=S_LO, le=S_HI, allow_inf_nan=False)
    speed_max: float = Field(default=1.5, ge=S_LO, le=S_HI, allow_inf_nan=False)
    target_error_mm: float = Field(
        default=5.0,
        ge=TARGET_ERROR_RANGE_MM[0],
        le=TARGET_ERROR_RANGE_MM[1],
        allow_inf_nan=False,
        description="RMS distance from the path the patient should stay within [mm]",
    )

    @model_validator(mode="after")
    def _limits(self) -> AssistanceIn:
        assistance_from(self.model_dump())  # minimum above maximum, a start outside them
        return self


class AssistanceOut(OutModel):
    """The stored assistance."""

    adaptive: bool
    guidance: float
    speed: float
    guidance_min: float
    guidance_max: float
    speed_min: float
    speed_max: float
    target_error_mm: float
