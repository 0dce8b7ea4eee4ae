"""Schemas of sessions, trials and trial metrics."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from myoreach.api.schemas.assistance import AssistanceIn, AssistanceOut
from myoreach.api.schemas.common import InModel, OutModel, UtcDatetime
from myoreach.services.sessions import MAX_SESSION_NOTES

Mode = Literal["open-loop", "closed-loop"]

#: A session option's name.
OptionKey = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
#: A session option's value: a short text, a bounded integer, a finite bounded number or a
#: flag (never NaN or infinity, which would make the session's JSON export invalid).
OptionValue = (
    bool
    | Annotated[int, Field(ge=-(10**9), le=10**9)]
    | Annotated[float, Field(ge=-1e9, le=1e9, allow_inf_nan=False)]
    | Annotated[str, Field(max_length=1000)]
)


#: Options the station acts on: name → (lowest, highest) value [s]. ``pass_duration_s``: every
#: pass runs exactly this long (a timed pass) instead of ending at the path's end;
#: ``pass_timeout_s``: a pass not at the path's end after this long ends ``stopped``
#: (default 120 s).
TIMING_OPTIONS: dict[str, tuple[float, float]] = {
    "pass_duration_s": (1.0, 3600.0),
    "pass_timeout_s": (1.0, 3600.0),
}


class SessionCreate(InModel):
    """Plan a session for a patient: mode, task path (circle, co-ptp, sine1, sine2) and the
    number of passes over it; ``plan_id``: the treatment plan it is given under (today within
    the plan, its mode, one of its paths). ``assistance``: path guidance and speed, fixed or
    adaptive (default: the plan's when given under one, else the paper's). ``options`` are
    kept with the session; the station acts on ``pass_duration_s`` (timed passes) and
    ``pass_timeout_s`` (seconds)."""

    patient_id: int = Field(ge=1)
    mode: Mode
    path: str = Field(pattern=r"^[a-z0-9_-]{1,64}$", examples=["circle"])
    passes: int = Field(default=1, ge=1, le=20, description="Passes over the path")
    plan_id: int | None = Field(
        default=None, ge=1, description="The patient's treatment plan the session is given under"
    )
    assistance: AssistanceIn | None = None
    options: dict[OptionKey, OptionValue] = Field(default_factory=dict, max_length=32)

    @field_validator("options")
    @classmethod
    def _timing_options(cls, options: dict[str, Any]) -> dict[str, Any]:
        for name, (lo, hi) in TIMING_OPTIONS.items():
            if name not in options:
                continue
            v = options[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
                raise ValueError(f"options.{name} must be a number of seconds in [{lo:g}, "
                                 f"{hi:g}], got {v!r}")  # fmt: skip
        return options


class SessionNotes(InModel):
    """The clinician's notes on a session (replace the previous ones)."""

    notes: str = Field(max_length=MAX_SESSION_NOTES, examples=["Tired after pass 2."])


class SessionOut(OutModel):
    """A session as the API shows it."""

    id: int
    patient_id: int
    clinician_id: int | None
    mode: str
    path: str
    status: str
    planned_passes: int
    plan_id: int | None
    notes: str
    end_reason: str
    assistance: AssistanceOut | None = Field(
        description="Path guidance and speed settings (null: the paper's, none and 1, fixed)"
    )
    started_at: UtcDatetime | None
    ended_at: UtcDatetime | None
    created_at: UtcDatetime
    station: dict[str, Any]


class TrialMetricsOut(OutModel):
    """Movement metrics of a trial (paper Eq. 16-19, SPARC). Speeds [m/s], time [s]."""

    smoothness: float
    range_deviation: float
    normalized_path_length: float
    sparc: float
    n_speed_peaks: int
    movement_time: float
    mean_speed: float
    max_speed: float
    classifier_accuracy: float | None
    extra: dict[str, Any]


class TrialOut(OutModel):
    """A pass (trial) with its true status and its metrics (None while running, or when the
    pass could not be scored). ``t_start``, ``t_end``: seconds since the session start;
    ``guidance``, ``speed``: the pass's path guidance and speed factor (null: stored before
    they were kept, the paper's 0 and 1); ``assistance_note``: why they changed from the
    previous pass (assist-as-needed)."""

    id: int
    index: int
    path: str
    status: str
    end_reason: str
    started_at: UtcDatetime | None
    ended_at: UtcDatetime | None
    t_start: float | None
    t_end: float | None
    guidance: float | None
    speed: float | None
    assistance_note: str
    metrics: TrialMetricsOut | None
