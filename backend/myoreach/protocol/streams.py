"""Data messages of the station's streams: EMG, intents, robot state, manual input, e-stop,
and the relay's own presence and statistics notices."""

from __future__ import annotations

from typing import Annotated, ClassVar

import msgspec
import numpy as np
import numpy.typing as npt

from myoreach.protocol._base import (
    Base,
    Coordinate,
    Count,
    Finite,
    Name,
    ProtocolError,
    Role,
    RowId,
    Text,
)

#: A probability.
Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
#: A velocity component [m/s] (the robot's limit is 0.25 m/s).
Speed = Annotated[float, msgspec.Meta(ge=-100.0, le=100.0)]
#: A force component [N].
Force = Annotated[float, msgspec.Meta(ge=-1e4, le=1e4)]
#: A joint position [rad].
Angle = Annotated[float, msgspec.Meta(ge=-100.0, le=100.0)]


class PeerStatus(Base, tag="peer_status"):
    """Relay's notice that a peer joined (``alive``) or was lost / left (not ``alive``)."""

    TOPIC: ClassVar[str] = "presence"
    peer_id: int
    role: Role
    name: Name
    alive: bool


class RelayStats(Base, tag="relay_stats"):
    """Relay counters, published periodically.

    Attributes:
        frames_in: frames received from peers.
        frames_forwarded: frames put on subscriber queues or in the journal.
        frames_rejected: frames refused with an ``ErrorReply``.
        frames_dropped: frames dropped by latest-wins or drop-oldest queues.
        peers: connected peers.
        journal_frames: frames the journal holds now.
        journal_lost: journaled frames never delivered to a journal subscriber (it fell
            further behind than the journal holds, or asked for frames already gone).
        peers_timed_out: connections closed because the peer fell silent.
    """

    TOPIC: ClassVar[str] = "relay.stats"
    frames_in: int
    frames_forwarded: int
    frames_rejected: int
    frames_dropped: int
    peers: int
    journal_frames: int = 0
    journal_lost: int = 0
    peers_timed_out: int = 0


class EmgChunk(Base, tag="emg_chunk"):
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
    source: Name
    fs: Annotated[float, msgspec.Meta(gt=0.0, le=1e6)]
    n_channels: Annotated[int, msgspec.Meta(ge=0, le=1024)]
    first_index: Count
    t_first: Finite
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


class Intent(Base, tag="intent"):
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
    cls: Annotated[int, msgspec.Meta(ge=0, le=8)]
    probabilities: Annotated[list[Probability], msgspec.Meta(max_length=16)]
    intensity: Annotated[float, msgspec.Meta(ge=0.0, le=1e3)]
    window_end_index: Annotated[int, msgspec.Meta(ge=-1, le=2**62)] = -1
    region: Annotated[str, msgspec.Meta(max_length=8)] = "M"
    stamps: Annotated[dict[Name, Finite], msgspec.Meta(max_length=16)] = msgspec.field(
        default_factory=dict
    )


class RobotState(Base, tag="robot_state"):
    """End-effector state published by the robot.

    Attributes:
        x, y: end-effector position in the robot base frame [m].
        vx, vy: end-effector velocity [m/s].
        fx, fy: interaction force [N].
        mode: ``open-loop``, ``closed-loop`` or ``idle``.
        estopped: emergency stop latched.
        intent_cls: class the controller is acting on.
        intent_seq: ``seq`` of the intent applied last (-1 if none).
        t_sim: station clock [s]; it never restarts while the robot process runs.
        t_state: the monotonic time this state refers to [s] (CLOCK_MONOTONIC, the clock of
            ``t_mono``: the recorder's one time base).
        q: UR5 joint positions [rad], 6 values (empty if the robot does not report them).
        paused: the robot holds still on a ``pause`` until ``resume``.
        protective_stop: protective (force-limit) stop latched; like the emergency stop it
            holds the arm until an ``estop_reset``.
        trial: index of the pass the robot is executing (-1: none, or still moving to the
            pass's start).
        moving_to_start: the robot is bringing the handle to a pass's start (or a
            ``move_to`` point); intents are ignored meanwhile.
        held: why the robot holds the arm at rest (a station peer was lost during session
            ``session_id``); empty when not held. It outlives that session: cleared by the
            next session start or a move after the session.
        session_id: the session the robot runs (-1: none; between a session's end and the
            next start).
        limits: safety limits that acted in the last control period (``estop``,
            ``force``, ``stale_intent``, ``workspace``, ``tcp_speed``...).
        guidance, speed: the path guidance and speed factor the controller applies
            (:mod:`myoreach.tasks.assistance`; 0 and 1 outside a pass).
    """

    TOPIC: ClassVar[str] = "robot.state"
    x: Coordinate
    y: Coordinate
    vx: Speed = 0.0
    vy: Speed = 0.0
    fx: Force = 0.0
    fy: Force = 0.0
    mode: Annotated[str, msgspec.Meta(max_length=16)] = "idle"
    estopped: bool = False
    intent_cls: Annotated[int, msgspec.Meta(ge=0, le=8)] = 0
    intent_seq: int = -1
    t_sim: Annotated[float, msgspec.Meta(ge=0.0, le=1e12)] = 0.0
    t_state: Finite = 0.0
    q: Annotated[list[Angle], msgspec.Meta(max_length=16)] = msgspec.field(default_factory=list)
    paused: bool = False
    protective_stop: bool = False
    trial: Annotated[int, msgspec.Meta(ge=-1, le=1000)] = -1
    moving_to_start: bool = False
    held: Text = ""
    limits: Annotated[list[Name], msgspec.Meta(max_length=16)] = msgspec.field(
        default_factory=list
    )
    session_id: RowId = -1
    guidance: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    speed: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 1.0


class ManualInput(Base, tag="manual_input"):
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
    effort: Finite = 0.0
    enabled: bool = True
    mvc_muscle: Name = ""


class Estop(Base, tag="estop"):
    """Emergency stop request; the robot latches it."""

    TOPIC: ClassVar[str] = "estop"
    reason: Text = ""


__all__ = [
    "Count",
    "EmgChunk",
    "Estop",
    "Intent",
    "ManualInput",
    "PeerStatus",
    "RelayStats",
    "RobotState",
]
