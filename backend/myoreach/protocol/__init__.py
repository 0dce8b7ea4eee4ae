"""The station's wire protocol: one versioned binary format shared by every live process.

Every frame is one MessagePack map encoding a :mod:`msgspec` struct of the tagged union
:data:`Message`; the tag is the field ``type``. Every message carries the protocol version
``v`` (a frame of another version is refused), the sender's monotonic clock ``t_mono`` [s]
and its sequence number ``seq`` (:class:`~myoreach.protocol._base.Base`).

- :mod:`~myoreach.protocol.control`: hello, welcome, subscribe, heartbeat, error, and
  the journal's envelope and gap notice; only between one peer and the relay.
- :mod:`~myoreach.protocol.streams`: EMG, intents, robot state, manual input, e-stop,
  presence and relay statistics.
- :mod:`~myoreach.protocol.session`: one type per session message (start, stop, pause,
  passes, state, host status, refusals...), on ``session.event``, and the pass results on
  ``trial.result``. No consumer parses a string.

Data messages name the topic they are published on (:func:`topic_of`). Numbers are bounded
per field: a NaN, an infinity or an out-of-range value makes the frame malformed.
"""

from myoreach.protocol._base import (
    PROTOCOL_VERSION,
    ROLES,
    ErrorCode,
    ProtocolError,
    Role,
    now,
)
from myoreach.protocol.codec import (
    DATA_TYPES,
    TOPICS,
    Message,
    decode,
    encode,
    stored_message,
    topic_of,
)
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
    ENDED,
    MAX_PASSES,
    Assistance,
    CommandRefused,
    DataGap,
    EmgDone,
    EstopReset,
    HostState,
    HostStatus,
    Mode,
    MoveTo,
    PatientIntent,
    Pause,
    PeerStats,
    Resume,
    SessionEnd,
    SessionStart,
    SessionState,
    SessionStatus,
    SessionStop,
    StartSession,
    TrialEnd,
    TrialResult,
    TrialStart,
    TrialStatus,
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

__all__ = [
    "DATA_TYPES",
    "ENDED",
    "MAX_PASSES",
    "PROTOCOL_VERSION",
    "ROLES",
    "TOPICS",
    "Assistance",
    "CommandRefused",
    "DataGap",
    "EmgChunk",
    "EmgDone",
    "ErrorCode",
    "ErrorReply",
    "Estop",
    "EstopReset",
    "Heartbeat",
    "Hello",
    "HostState",
    "HostStatus",
    "Intent",
    "JournalGap",
    "Journaled",
    "ManualInput",
    "Message",
    "Mode",
    "MoveTo",
    "PatientIntent",
    "Pause",
    "PeerStats",
    "PeerStatus",
    "ProtocolError",
    "RelayStats",
    "Resume",
    "RobotState",
    "Role",
    "SessionEnd",
    "SessionStart",
    "SessionState",
    "SessionStatus",
    "SessionStop",
    "StartSession",
    "Subscribe",
    "TrialEnd",
    "TrialResult",
    "TrialStart",
    "TrialStatus",
    "Welcome",
    "decode",
    "encode",
    "now",
    "stored_message",
    "topic_of",
]
