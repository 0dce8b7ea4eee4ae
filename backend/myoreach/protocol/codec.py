"""One frame = one MessagePack map of a message of the tagged union :data:`Message`."""

from __future__ import annotations

from typing import Final

import msgspec

from myoreach.protocol._base import PROTOCOL_VERSION, Base, ProtocolError
from myoreach.protocol.control import (
    ErrorReply,
    Heartbeat,
    Hello,
    Journaled,
    JournalGap,
    Subscribe,
    Welcome,
)
from myoreach.protocol.session import (
    CommandRefused,
    DataGap,
    EmgDone,
    EstopReset,
    HostStatus,
    MoveTo,
    PatientIntent,
    Pause,
    PeerStats,
    Resume,
    SessionEnd,
    SessionStart,
    SessionState,
    SessionStop,
    StartSession,
    TrialEnd,
    TrialResult,
    TrialStart,
)
from myoreach.protocol.streams import (
    EmgChunk,
    Estop,
    Intent,
    ManualInput,
    PeerStatus,
    RelayStats,
    RobotState,
)

Message = (
    Hello
    | Welcome
    | Subscribe
    | Heartbeat
    | ErrorReply
    | Journaled
    | JournalGap
    | PeerStatus
    | RelayStats
    | EmgChunk
    | Intent
    | RobotState
    | ManualInput
    | Estop
    | StartSession
    | SessionStart
    | SessionStop
    | Pause
    | Resume
    | EstopReset
    | MoveTo
    | TrialStart
    | TrialEnd
    | SessionEnd
    | SessionState
    | CommandRefused
    | HostStatus
    | PeerStats
    | EmgDone
    | PatientIntent
    | DataGap
    | TrialResult
)

#: Message types that are published on a topic and forwarded by the relay.
DATA_TYPES: Final[tuple[type[Base], ...]] = tuple(
    t for t in Message.__args__ if isinstance(getattr(t, "TOPIC", None), str)
)
#: Every topic, once, in a stable order.
TOPICS: Final[tuple[str, ...]] = tuple(dict.fromkeys(t.TOPIC for t in DATA_TYPES))  # type: ignore[attr-defined]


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
            anything that is not a valid message of this version (including a number out of
            its field's range, NaN or infinity).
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


def stored_message(kind: str, payload: object) -> Message | None:
    """The message a ``session_events`` row holds: the station recorder stores a message's
    own fields under its tag as ``kind`` (:func:`myoreach.live.recording.event_payload`), so
    the row reads back as that message, typed and checked like a frame. ``None`` for a row
    that is not a message (``started``, ``peer_lost``...) or does not fit its type (a row
    written by an older version).
    """
    if not isinstance(payload, dict):
        return None
    try:
        return msgspec.convert({**payload, "type": kind}, Message)
    except msgspec.ValidationError:
        return None


def _peek_version(frame: bytes | bytearray | memoryview) -> int:
    try:
        return _header_decoder.decode(frame).v
    except (msgspec.DecodeError, msgspec.ValidationError):
        return -1


def topic_of(msg: Message) -> str | None:
    """Topic a data message is published on, ``None`` for control messages."""
    topic = getattr(type(msg), "TOPIC", None)
    return topic if isinstance(topic, str) else None
