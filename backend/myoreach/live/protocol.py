"""The station's wire protocol: one versioned binary format shared by every live process.

Every frame is one MessagePack map encoding a :mod:`msgspec` struct of the tagged union
:data:`Message`. The tag is the field ``type``; every message carries

- ``v``: protocol version (:data:`PROTOCOL_VERSION`); a frame of another version is refused,
- ``t_mono``: sender's ``time.monotonic()`` when the frame was built [s] (CLOCK_MONOTONIC is
  shared by all processes of one machine, so differences between processes are latencies),
- ``seq``: sender's sequence number, increasing by one per frame it sends.

Data messages name the topic they are published on (:func:`topic_of`); control messages
(hello, welcome, subscribe, heartbeat, error) travel only between a peer and the relay.
"""

from __future__ import annotations

import time
from typing import ClassVar, Final, Literal

import msgspec
import numpy as np
import numpy.typing as npt

#: Version of this protocol; bump on any incompatible change of a message.
PROTOCOL_VERSION: Final[int] = 1

Role = Literal["sensor", "host", "robot", "dashboard", "recorder", "api"]
ROLES: Final[tuple[str, ...]] = ("sensor", "host", "robot", "dashboard", "recorder", "api")

ErrorCode = Literal[
    "malformed", "oversized", "unauthenticated", "version", "forbidden", "unexpected"
]


class ProtocolError(ValueError):
    """A frame could not be decoded into a valid message.

    Attributes:
        code: machine-readable reason, one of :data:`ErrorCode`.
    """

    def __init__(self, code: ErrorCode, detail: str) -> None:
        super().__init__(f"{code}: {detail}")
        self.code: ErrorCode = code
        self.detail = detail


class _Base(msgspec.Struct, tag_field="type", kw_only=True, forbid_unknown_fields=True):
    """Fields common to every message (see the module docstring)."""

    v: int = PROTOCOL_VERSION
    t_mono: float = 0.0
    seq: int = 0


# ---------------------------------------------------------------- control messages


class Hello(_Base, tag="hello"):
    """First frame of a peer: its role, the station token and the topics it subscribes to.

    ``timeout_s`` > 0 asks the relay for a longer silence timeout than the station's default
    for this peer (peers that are not safety-critical, e.g. the recorder or a session
    runner, ride out load spikes); the relay never goes below its default nor above 10 s.
    """

    role: Role
    token: str
    name: str = ""
    subscribe: list[str] = msgspec.field(default_factory=list)
    timeout_s: float = 0.0


class Welcome(_Base, tag="welcome"):
    """Relay's answer to a valid :class:`Hello`.

    Attributes:
        peer_id: id the relay gave this connection.
        heartbeat_s: interval at which both sides send heartbeats [s].
        timeout_s: silence after which the other side is considered lost [s].
        max_frame_bytes: largest frame the relay accepts [bytes].
    """

    peer_id: int
    heartbeat_s: float
    timeout_s: float
    max_frame_bytes: int


class Subscribe(_Base, tag="subscribe"):
    """Replace the peer's set of subscribed topics."""

    topics: list[str]


class Heartbeat(_Base, tag="heartbeat"):
    """Liveness beacon, sent every ``heartbeat_s`` by peers and relay."""


class ErrorReply(_Base, tag="error"):
    """The relay refused a frame; the frame was dropped and nothing else changed.

    Attributes:
        code: reason (:data:`ErrorCode`).
        detail: human-readable explanation.
        ref_seq: ``seq`` of the refused frame when it could be read, else -1.
    """

    code: ErrorCode
    detail: str
    ref_seq: int = -1


# ---------------------------------------------------------------- data messages


class PeerStatus(_Base, tag="peer_status"):
    """Relay's notice that a peer joined (``alive``) or was lost / left (not ``alive``)."""

    TOPIC: ClassVar[str] = "presence"
    peer_id: int
    role: Role
    name: str
    alive: bool


class RelayStats(_Base, tag="relay_stats"):
    """Relay counters, published periodically.

    Attributes:
        frames_in: frames received from peers.
        frames_forwarded: frames put on subscriber queues.
        frames_rejected: frames refused with an :class:`ErrorReply`.
        frames_dropped: frames dropped by latest-wins or drop-oldest queues.
        peers: connected peers.
    """

    TOPIC: ClassVar[str] = "relay.stats"
    frames_in: int
    frames_forwarded: int
    frames_rejected: int
    frames_dropped: int
    peers: int


class EmgChunk(_Base, tag="emg_chunk"):
    """A block of raw sEMG samples.

    Attributes:
        source: name of the EMG source (``virtual``, ``replay``, ``lsl``...).
        fs: sampling rate [Hz].
        n_channels: number of channels.
        first_index: index of the first sample since the source started.
        t_first: source time of the first sample [s] (source clock).
        data: samples, float32 little-endian, row-major ``(n_samples, n_channels)``, volts.
    """

    TOPIC: ClassVar[str] = "emg"
    source: str
    fs: float
    n_channels: int
    first_index: int
    t_first: float
    data: bytes

    @property
    def n_samples(self) -> int:
        """Number of samples in the chunk."""
        return len(self.data) // (4 * self.n_channels) if self.n_channels > 0 else 0

    def samples(self) -> npt.NDArray[np.float32]:
        """The samples as an array ``(n_samples, n_channels)`` float32 [V].

        Raises:
            ProtocolError: the payload size is not a whole number of rows.
        """
        if self.n_channels <= 0 or len(self.data) % (4 * self.n_channels) != 0:
            raise ProtocolError(
                "malformed",
                f"emg payload of {len(self.data)} bytes is not rows of {self.n_channels} float32",
            )
        return np.frombuffer(self.data, dtype="<f4").reshape(-1, self.n_channels)

    @classmethod
    def from_array(
        cls,
        samples: npt.ArrayLike,
        *,
        source: str,
        fs: float,
        first_index: int,
        t_first: float,
    ) -> EmgChunk:
        """Build a chunk from samples ``(n_samples, n_channels)`` [V]."""
        arr = np.ascontiguousarray(samples, dtype="<f4")
        if arr.ndim != 2:
            raise ValueError(f"samples must be (n_samples, n_channels), got shape {arr.shape}")
        return cls(
            source=source,
            fs=float(fs),
            n_channels=int(arr.shape[1]),
            first_index=int(first_index),
            t_first=float(t_first),
            data=arr.tobytes(),
        )


class Intent(_Base, tag="intent"):
    """A classified motion intention.

    Attributes:
        cls: class 0 rest, 1..8 directions clockwise from forward.
        probabilities: class probabilities (length 9) after post-processing input.
        intensity: EMG intensity in [0, 1] (normalised envelope).
        window_end_index: EMG sample index of the window's last sample.
        region: model region used, ``L``, ``M`` or ``R``.
        stamps: monotonic time each stage finished, by stage name [s].
    """

    TOPIC: ClassVar[str] = "intent"
    cls: int
    probabilities: list[float]
    intensity: float
    window_end_index: int = -1
    region: str = "M"
    stamps: dict[str, float] = msgspec.field(default_factory=dict)


class RobotState(_Base, tag="robot_state"):
    """End-effector state published by the robot.

    Attributes:
        x, y: end-effector position in the robot base frame [m].
        vx, vy: end-effector velocity [m/s].
        fx, fy: interaction force [N].
        mode: ``open-loop``, ``closed-loop`` or ``idle``.
        estopped: emergency stop latched.
        intent_cls: class the controller is acting on.
        intent_seq: ``seq`` of the intent applied last (-1 if none).
        t_sim: simulation time [s].
        q: UR5 joint positions [rad], 6 values (empty if the robot does not report them).
        paused: the robot holds still on a ``pause`` session event until ``resume``.
        protective_stop: protective (force-limit) stop latched; like the emergency stop it
            holds the arm until a ``reset`` or ``estop_reset``.
    """

    TOPIC: ClassVar[str] = "robot.state"
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    fx: float = 0.0
    fy: float = 0.0
    mode: str = "idle"
    estopped: bool = False
    intent_cls: int = 0
    intent_seq: int = -1
    t_sim: float = 0.0
    q: list[float] = msgspec.field(default_factory=list)
    paused: bool = False
    protective_stop: bool = False


class SessionEvent(_Base, tag="session_event"):
    """A session event (start, trial start/end, pause, interrupted...)."""

    TOPIC: ClassVar[str] = "session.event"
    session_id: int
    kind: str
    detail: str = ""


class TrialResult(_Base, tag="trial_result"):
    """Metrics of one finished trial (Eq. 16–19), by metric name."""

    TOPIC: ClassVar[str] = "trial.result"
    session_id: int
    trial: int
    metrics: dict[str, float]


class ManualInput(_Base, tag="manual_input"):
    """A person steering the virtual patient ("be the patient", e.g. arrow keys).

    The virtual-patient sensor applies it through :class:`myoreach.patient.ManualInput`: the
    patient's muscles push in ``direction`` with ``effort``, and their EMG goes through the
    host's classifiers to the robot as usual.

    Attributes:
        direction: intended class, 0 rest or 1..8 (1 forward, clockwise).
        effort: fraction of the patient's maximum hand force, in [0, 1].
        enabled: ``False`` hands the patient back to its own behaviour (path following).
        mvc_muscle: when not empty, the calibration wizard asks for a maximal voluntary
            contraction of this muscle (a name of :data:`myoreach.channels.CHANNEL_NAMES`);
            ``direction`` and ``effort`` (1) are then the maximal push that loads it most,
            which a sensor that cannot synthesise an MVC of one muscle performs instead.
    """

    TOPIC: ClassVar[str] = "patient.manual"
    direction: int = 0
    effort: float = 0.0
    enabled: bool = True
    mvc_muscle: str = ""


class Estop(_Base, tag="estop"):
    """Emergency stop request; the robot latches it."""

    TOPIC: ClassVar[str] = "estop"
    reason: str = ""


Message = (
    Hello
    | Welcome
    | Subscribe
    | Heartbeat
    | ErrorReply
    | PeerStatus
    | RelayStats
    | EmgChunk
    | Intent
    | RobotState
    | SessionEvent
    | TrialResult
    | ManualInput
    | Estop
)

#: Message types that are published on a topic and forwarded by the relay.
DATA_TYPES: Final[tuple[type[_Base], ...]] = (
    PeerStatus,
    RelayStats,
    EmgChunk,
    Intent,
    RobotState,
    SessionEvent,
    TrialResult,
    ManualInput,
    Estop,
)
TOPICS: Final[tuple[str, ...]] = tuple(t.TOPIC for t in DATA_TYPES)  # type: ignore[attr-defined]


class _Header(msgspec.Struct):
    """Only the version of a frame, read when the full decode fails."""

    v: int = -1


_encoder = msgspec.msgpack.Encoder()
_decoder: msgspec.msgpack.Decoder[Message] = msgspec.msgpack.Decoder(Message)
_header_decoder = msgspec.msgpack.Decoder(_Header)


def encode(msg: Message) -> bytes:
    """Encode a message into one binary frame."""
    return _encoder.encode(msg)


def decode(frame: bytes | bytearray | memoryview) -> Message:
    """Decode one frame.

    Raises:
        ProtocolError: code ``version`` for another protocol version, ``malformed`` for
            anything that is not a valid message of this version.
    """
    try:
        msg = _decoder.decode(frame)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        version = _peek_version(frame)
        if version not in (-1, PROTOCOL_VERSION):
            raise ProtocolError(
                "version", f"protocol version {version}, expected {PROTOCOL_VERSION}"
            ) from exc
        raise ProtocolError("malformed", str(exc)) from exc
    if msg.v != PROTOCOL_VERSION:
        raise ProtocolError("version", f"protocol version {msg.v}, expected {PROTOCOL_VERSION}")
    return msg


def _peek_version(frame: bytes | bytearray | memoryview) -> int:
    try:
        return _header_decoder.decode(frame).v
    except (msgspec.DecodeError, msgspec.ValidationError):
        return -1


def topic_of(msg: Message) -> str | None:
    """Topic a data message is published on, ``None`` for control messages."""
    topic = getattr(type(msg), "TOPIC", None)
    return topic if isinstance(topic, str) else None


def now() -> float:
    """The monotonic clock used in ``t_mono`` and intent stamps [s]."""
    return time.monotonic()
