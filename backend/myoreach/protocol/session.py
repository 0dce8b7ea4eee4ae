"""The session's messages, one type each, all on the ``session.event`` topic.

Commands, from the API or the dashboard:

- :class:`StartSession`: the session's plan (patient, mode, path, passes). The station's
  session service (in the recorder process, :mod:`myoreach.live.conductor`) accepts it with
  a :class:`SessionStart` and runs it: it announces each pass, watches the robot, ends the
  pass and the session, and stores them.
- :class:`SessionStop`, :class:`Pause`, :class:`Resume`: the clinician's Stop, Pause and
  Resume.
- :class:`EstopReset`: clears a latched emergency or protective stop, and moves nothing.
- :class:`MoveTo`: bring the handle to a point at the robot's homing speed (a deliberate,
  confirmed action; refused while a stop is latched or a pass runs).

The session service's announcements: :class:`TrialStart` (the robot brings the handle to
the pass's start, then runs the pass), :class:`TrialEnd`, :class:`SessionEnd`, and
:class:`SessionState` several times a second (what the dashboard and the API show).

Answers of the station's processes: :class:`CommandRefused`, :class:`HostStatus`,
:class:`PeerStats`, :class:`EmgDone`, :class:`DataGap`; and from the virtual patient's
sensor, :class:`PatientIntent` (what the patient pushes toward, to measure the chain's
response from).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import msgspec

from myoreach.protocol._base import (
    Base,
    Coordinate,
    Count,
    Name,
    NonNegative,
    RowId,
    Text,
)
from myoreach.tasks.assistance import (
    GUIDANCE_RANGE,
    PAPER_ASSISTANCE,
    SPEED_RANGE,
    TARGET_ERROR_RANGE_MM,
)

TOPIC = "session.event"

Mode = Literal["open-loop", "closed-loop"]
#: Status of a session (``sessions.status``).
SessionStatus = Literal[
    "planned", "running", "completed", "stopped", "interrupted", "emergency_stopped"
]
#: Status of a pass (``trials.status``).
TrialStatus = Literal["running", "completed", "stopped", "interrupted"]
#: Statuses a session ends with.
ENDED: tuple[str, ...] = ("completed", "stopped", "interrupted", "emergency_stopped")

#: Longest pass the plan may ask for [s].
MAX_PASS_S = 3600.0
#: Most passes of one session.
MAX_PASSES = 20


class _SessionMessage(Base):
    TOPIC: ClassVar[str] = TOPIC


class _Plan(_SessionMessage):
    """A session's plan.

    Attributes:
        session_id: the ``sessions`` row (it must exist).
        patient_id: the session's patient (``None``: none, the host emits no intents).
        mode: training mode.
        path: task path name of every pass.
        passes: number of passes over the path.
        pass_timeout_s: a pass that has not reached the path's end after this much running
            time (pauses excluded) ends as ``stopped`` [s].
        pass_duration_s: > 0: every pass runs exactly this long and ends ``completed``
            whether or not the path's end was reached (fixed-duration measurements) [s].
        by: who asked (the audit log's actor).
    """

    session_id: RowId
    patient_id: RowId | None = None
    mode: Mode = "open-loop"
    path: Name = "circle"
    passes: Annotated[int, msgspec.Meta(ge=1, le=MAX_PASSES)] = 1
    pass_timeout_s: Annotated[float, msgspec.Meta(ge=1.0, le=MAX_PASS_S)] = 120.0
    pass_duration_s: Annotated[float, msgspec.Meta(ge=0.0, le=MAX_PASS_S)] = 0.0
    by: Name = ""


Guidance = Annotated[float, msgspec.Meta(ge=GUIDANCE_RANGE[0], le=GUIDANCE_RANGE[1])]
SpeedFactor = Annotated[float, msgspec.Meta(ge=SPEED_RANGE[0], le=SPEED_RANGE[1])]


class Assistance(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A session's assistance (:class:`myoreach.tasks.assistance.AssistanceSettings`, as
    the session's row holds it): the first pass's path guidance and speed factor and, when
    ``adaptive``, the limits of the assist-as-needed rule."""

    adaptive: bool = PAPER_ASSISTANCE.adaptive
    guidance: Guidance = PAPER_ASSISTANCE.guidance
    speed: SpeedFactor = PAPER_ASSISTANCE.speed
    guidance_min: Guidance = PAPER_ASSISTANCE.guidance_min
    guidance_max: Guidance = PAPER_ASSISTANCE.guidance_max
    speed_min: SpeedFactor = PAPER_ASSISTANCE.speed_min
    speed_max: SpeedFactor = PAPER_ASSISTANCE.speed_max
    target_error_mm: Annotated[
        float, msgspec.Meta(ge=TARGET_ERROR_RANGE_MM[0], le=TARGET_ERROR_RANGE_MM[1])
    ] = PAPER_ASSISTANCE.target_error_mm


class StartSession(_Plan, tag="start_session"):
    """The API's or the dashboard's request to run a planned session. The session service
    marks it running and accepts it with a :class:`SessionStart`, or refuses it with a
    :class:`CommandRefused` (another session runs, the row does not exist or is not
    planned)."""


class SessionStart(_Plan, tag="session_start"):
    """The session service runs this session from now on (its ``t_mono`` is the session's
    time 0): the robot switches to ``mode`` once at rest, the host loads the patient's
    models, the sensor and the recorder follow it. ``assistance``: the session's, as
    stored with it (each pass's settings come with its :class:`TrialStart`)."""

    assistance: Assistance = msgspec.field(default_factory=Assistance)


class SessionStop(_SessionMessage, tag="session_stop"):
    """The clinician stops the session: the running pass ends ``stopped`` (stored with its
    metrics), then the session."""

    session_id: RowId
    by: Name = ""


class Pause(_SessionMessage, tag="pause"):
    """Hold the arm still (intents ignored) until :class:`Resume`; the pass's clock stops."""

    session_id: RowId
    reason: Text = ""


class Resume(_SessionMessage, tag="resume"):
    """Follow the intents again after a :class:`Pause`."""

    session_id: RowId


class EstopReset(_SessionMessage, tag="estop_reset"):
    """Clear a latched emergency or protective stop; the arm stays where it is, at rest."""

    by: Name = ""


class MoveTo(_SessionMessage, tag="move_to"):
    """Bring the handle to ``(x, y)`` [m] at the robot's homing speed (refused while a stop
    is latched or a pass runs)."""

    x: Coordinate
    y: Coordinate
    by: Name = ""


class TrialStart(_SessionMessage, tag="trial_start"):
    """Pass ``index`` (from 0) begins: the robot brings the handle to ``(start_x, start_y)``
    [m], then reports ``trial == index`` in its state and follows the intents with the
    pass's path ``guidance`` and ``speed`` factor (:mod:`myoreach.tasks.assistance`); the
    virtual patient starts following ``path`` once the robot reports the pass. ``note``:
    why the assistance changed from the previous pass (assist-as-needed), or empty."""

    session_id: RowId
    index: Annotated[int, msgspec.Meta(ge=0, le=1000)]
    path: Name
    start_x: Coordinate
    start_y: Coordinate
    guidance: Guidance = 0.0
    speed: SpeedFactor = 1.0
    note: Text = ""


class TrialEnd(_SessionMessage, tag="trial_end"):
    """Pass ``index`` ended with ``status`` (the robot rests, the patient rests)."""

    session_id: RowId
    index: Annotated[int, msgspec.Meta(ge=0, le=1000)]
    status: TrialStatus
    reason: Text = ""


class SessionEnd(_SessionMessage, tag="session_end"):
    """The session ended with ``status`` and is closed in the database; the host and the
    robot answer with their :class:`PeerStats`."""

    session_id: RowId
    status: SessionStatus
    reason: Text = ""


class SessionState(_SessionMessage, tag="session_state"):
    """Where the station's session stands (published several times a second while one runs,
    and once when a dashboard joins).

    Attributes:
        session_id: the session (-1: none has run since the recorder started).
        status: the session's status (``running`` until it ends).
        patient_id, mode, path, passes: the plan.
        trial: index of the current pass (-1 before the first).
        trial_status: ``starting`` (the handle is brought to the start), ``running``,
            ``paused``, or the status the last pass ended with.
        progress: fraction of the current pass's path done, in [0, 1].
        completed: passes stored so far.
        reason: why the session is paused or ended (empty otherwise).
        adaptive: the session adapts its assistance from pass to pass (assist-as-needed).
        guidance, speed: the current (or last) pass's path guidance and speed factor.
        assistance_note: why they changed from the previous pass (empty: they did not).
    """

    session_id: RowId
    status: SessionStatus
    patient_id: RowId | None = None
    mode: Mode = "open-loop"
    path: Name = ""
    passes: Annotated[int, msgspec.Meta(ge=0, le=MAX_PASSES)] = 0
    trial: Annotated[int, msgspec.Meta(ge=-1, le=1000)] = -1
    trial_status: Name = ""
    progress: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    completed: Count = 0
    reason: Text = ""
    adaptive: bool = False
    guidance: Guidance = 0.0
    speed: SpeedFactor = 1.0
    assistance_note: Text = ""


class CommandRefused(_SessionMessage, tag="command_refused"):
    """A process refused a command; nothing changed (``command``: the refused message's
    type, e.g. ``session_start``, ``mode``, ``manual_input``, ``move_to``)."""

    command: Name
    reason: Text
    session_id: RowId = -1
    by: Name = ""


HostState = Literal["loading", "ready", "error"]


class HostStatus(_SessionMessage, tag="host_status"):
    """The host's models for one session: ``loading`` (no intents until they are in),
    ``ready`` (the model serving each region), or ``error`` (no intents for that session:
    the robot rests).

    Attributes:
        session_id: the session (-1 before any).
        state: see above.
        patient_id: the session's patient (``None``: the session named none).
        message: one human-readable line for the clinician.
        models: region (``L``, ``M``, ``R``) → id of the registered model serving it.
        notes: how each region's model was chosen (own, all-region, nearest region).
    """

    state: HostState
    patient_id: RowId | None
    message: Text
    session_id: RowId = -1
    models: dict[Annotated[str, msgspec.Meta(max_length=8)], int] = msgspec.field(
        default_factory=dict
    )
    notes: Annotated[list[Text], msgspec.Meta(max_length=16)] = msgspec.field(
        default_factory=list
    )


class PeerStats(_SessionMessage, tag="peer_stats"):
    """A process's counters at a session's end (``role``: ``host``, ``robot``...)."""

    session_id: RowId
    role: Name
    counters: dict[Name, Any]


class EmgDone(_SessionMessage, tag="emg_done"):
    """The sensor's fixed-duration stream ended after ``samples`` samples."""

    session_id: RowId
    samples: Count


class PatientIntent(_SessionMessage, tag="patient_intent"):
    """The virtual patient changed the class it pushes toward (its EMG changes from
    ``t_session`` on; its reaction time is before it). Published by the virtual patient's
    sensor during a session, stored with it; the chain's response is measured from it.

    Attributes:
        session_id: the running session.
        cls: class 0 rest, 1..8 directions.
        t_session: when the change is in the EMG stream, in seconds since the session's
            start (its ``session_start``) [s].
    """

    session_id: RowId
    cls: Annotated[int, msgspec.Meta(ge=0, le=8)]
    t_session: Annotated[float, msgspec.Meta(ge=-60.0, le=1e7)]


class DataGap(_SessionMessage, tag="data_gap"):
    """The recorder found samples of ``stream`` missing and stored the gap.

    Attributes:
        session_id: the session.
        stream: ``emg``, ``robot.state``, ``intent`` or ``journal``.
        first_index: for EMG, the source's index of the first missing sample (-1 unknown).
        n_samples: for EMG, the number of missing samples (-1 unknown).
        t: session time of the gap's start [s].
        duration_s: the gap's length [s].
    """

    session_id: RowId
    stream: Name
    first_index: Annotated[int, msgspec.Meta(ge=-1, le=2**62)] = -1
    n_samples: Annotated[int, msgspec.Meta(ge=-1, le=2**62)] = -1
    t: NonNegative = 0.0
    duration_s: NonNegative = 0.0


class TrialResult(Base, tag="trial_result"):
    """A stored pass: its status and metrics (Eq. 16-19 and more), by metric name, exactly
    as the database holds them (metrics empty when the pass could not be scored)."""

    TOPIC: ClassVar[str] = "trial.result"
    session_id: RowId
    trial: Annotated[int, msgspec.Meta(ge=0, le=1000)]
    status: TrialStatus = "completed"
    metrics: dict[Name, float] = msgspec.field(default_factory=dict)


SESSION_TYPES: tuple[type[Base], ...] = (
    StartSession,
    SessionStart,
    SessionStop,
    Pause,
    Resume,
    EstopReset,
    MoveTo,
    TrialStart,
    TrialEnd,
    SessionEnd,
    SessionState,
    CommandRefused,
    HostStatus,
    PeerStats,
    EmgDone,
    PatientIntent,
    DataGap,
    TrialResult,
)
