"""Schema of a session's (or a treatment plan's) assistance: path guidance and speed, fixed
or adapted from pass to pass (assist-as-needed, :mod:`myoreach.tasks.assistance`)."""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from myoreach.api.schemas.common import InModel, OutModel
from myoreach.tasks.assistance import (
    GUIDANCE_RANGE,
    PAPER_ASSISTANCE,
    SPEED_RANGE,
    TARGET_ERROR_RANGE_MM,
    assistance_from,
)

#: The defaults are the paper's session (one place: :data:`PAPER_ASSISTANCE`).
PAPER = PAPER_ASSISTANCE


def _guidance(default: float, **kw: Any) -> Any:
    return Field(default=default, ge=GUIDANCE_RANGE[0], le=GUIDANCE_RANGE[1],
                 allow_inf_nan=False, **kw)  # fmt: skip


def _speed(default: float, **kw: Any) -> Any:
    return Field(default=default, ge=SPEED_RANGE[0], le=SPEED_RANGE[1], allow_inf_nan=False,
                 **kw)  # fmt: skip


class AssistanceIn(InModel):
    """Path guidance (0: none, 1: a 400 N/m spring toward the path, at most 4 N) and speed
    factor (1: the paper's 4 N / 6.5 N) of the first pass; ``adaptive``: assist-as-needed
    changes them after every pass from the pass's error, within the limits (the rule:
    docs/tasks_metrics.md). The default is the paper's: no guidance, speed 1, fixed."""

    adaptive: bool = PAPER.adaptive
    guidance: float = _guidance(PAPER.guidance, examples=[0.5])
    speed: float = _speed(PAPER.speed, examples=[1.0])
    guidance_min: float = _guidance(PAPER.guidance_min)
    guidance_max: float = _guidance(PAPER.guidance_max)
    speed_min: float = _speed(PAPER.speed_min)
    speed_max: float = _speed(PAPER.speed_max)
    target_error_mm: float = Field(
        default=PAPER.target_error_mm,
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
