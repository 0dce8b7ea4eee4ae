"""What every frame of the station's protocol has in common: version, clock, sequence number.

Also the bounded field types the messages use: msgspec checks them while decoding, so a frame
with a NaN, an infinite or an out-of-range number, an over-long string or list is refused
before any process sees it (a NaN compares false with every bound).
"""

from __future__ import annotations

import time
from typing import Annotated, Final, Literal

import msgspec

#: Version of this protocol; bump on any incompatible change of a message.
PROTOCOL_VERSION: Final[int] = 2

Role = Literal["sensor", "host", "robot", "dashboard", "recorder", "api"]
ROLES: Final[tuple[str, ...]] = ("sensor", "host", "robot", "dashboard", "recorder", "api")

ErrorCode = Literal[
    "malformed", "oversized", "unauthenticated", "version", "forbidden", "unexpected"
]

#: A finite number (no NaN, no infinity, |x| <= 1e12).
Finite = Annotated[float, msgspec.Meta(ge=-1e12, le=1e12)]
#: A finite number >= 0.
NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=1e12)]
#: A position coordinate in the robot base frame [m] (the workspace is 0.6 m x 0.3 m).
Coordinate = Annotated[float, msgspec.Meta(ge=-5.0, le=5.0)]
#: An id of a database row (sessions, patients); -1 = none.
RowId = Annotated[int, msgspec.Meta(ge=-1, le=2**62)]
#: A counter or index >= 0.
Count = Annotated[int, msgspec.Meta(ge=0, le=2**62)]
#: A short name (peer names, sources, reasons' keys).
Name = Annotated[str, msgspec.Meta(max_length=64)]
#: A human-readable line (reasons, messages).
Text = Annotated[str, msgspec.Meta(max_length=2000)]


class ProtocolError(ValueError):
    """A frame could not be decoded into a valid message.

    Attributes:
        code: machine-readable reason, one of :data:`ErrorCode`.
    """

    def __init__(self, code: ErrorCode, detail: str) -> None:
        super().__init__(f"{code}: {detail}")
        self.code: ErrorCode = code
        self.detail = detail


class Base(msgspec.Struct, tag_field="type", kw_only=True, forbid_unknown_fields=True):
    """Fields common to every message.

    Attributes:
        v: protocol version (:data:`PROTOCOL_VERSION`); a frame of another version is refused.
        t_mono: sender's ``time.monotonic()`` when the frame was built [s] (CLOCK_MONOTONIC
            is shared by all processes of one machine, so differences between processes are
            latencies).
        seq: sender's sequence number, increasing by one per frame it sends.
    """

    v: int = PROTOCOL_VERSION
    t_mono: float = 0.0
    seq: int = 0


def now() -> float:
    """The monotonic clock used in ``t_mono`` and intent stamps [s]."""
    return time.monotonic()
