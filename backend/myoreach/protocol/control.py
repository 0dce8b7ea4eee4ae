"""Control messages: they travel only between one peer and the relay, never on a topic."""

from __future__ import annotations

from typing import Annotated

import msgspec

from myoreach.protocol._base import (
    Base,
    Count,
    ErrorCode,
    Name,
    NonNegative,
    Role,
    Text,
)

#: A topic name in a subscription.
TopicName = Annotated[str, msgspec.Meta(max_length=32)]


class Hello(Base, tag="hello"):
    """First frame of a peer: its role, the station token and the topics it subscribes to.

    Attributes:
        role: the peer's role.
        token: the station token.
        name: free-form name shown in presence notices.
        subscribe: topics to receive (each one of the protocol's topics).
        timeout_s: > 0 asks the relay for a longer silence timeout than the station's
            default for this peer (peers that are not safety-critical, e.g. the recorder,
            ride out load spikes); the relay never goes below its default nor above its
            maximum [s].
        journal: receive the journaled topics from the relay's journal, each frame wrapped
            in a :class:`Journaled` with its journal number, instead of through a bounded
            queue: nothing is dropped while the journal holds it and no publisher ever
            waits for this peer (the recorder, the calibration's EMG capture).
        resume_epoch: with ``journal``, the relay epoch (:attr:`Welcome.epoch`) of
            ``resume_after``; empty for a first connection.
        resume_after: with ``journal`` and the same epoch, the last journal number this
            peer received: the relay resends everything after it that it still holds.
    """

    role: Role
    token: Annotated[str, msgspec.Meta(max_length=512)]
    name: Name = ""
    subscribe: Annotated[list[TopicName], msgspec.Meta(max_length=32)] = msgspec.field(
        default_factory=list
    )
    timeout_s: NonNegative = 0.0
    journal: bool = False
    resume_epoch: Name = ""
    resume_after: Annotated[int, msgspec.Meta(ge=-1, le=2**62)] = -1


class Welcome(Base, tag="welcome"):
    """Relay's answer to a valid :class:`Hello`.

    Attributes:
        peer_id: id the relay gave this connection.
        heartbeat_s: interval at which both sides send heartbeats [s].
        timeout_s: silence after which the other side is considered lost [s].
        max_frame_bytes: largest frame the relay accepts [bytes].
        epoch: random id of this relay run; journal numbers are only comparable within one.
        journal_next: journal number the next journaled frame will get.
    """

    peer_id: int
    heartbeat_s: float
    timeout_s: float
    max_frame_bytes: int
    epoch: Name = ""
    journal_next: Count = 0


class Subscribe(Base, tag="subscribe"):
    """Replace the peer's set of subscribed topics."""

    topics: Annotated[list[TopicName], msgspec.Meta(max_length=32)]


class Heartbeat(Base, tag="heartbeat"):
    """Liveness beacon, sent every ``heartbeat_s`` by peers and relay."""


class ErrorReply(Base, tag="error"):
    """The relay refused a frame; the frame was dropped and nothing else changed.

    Attributes:
        code: reason (:data:`ErrorCode`).
        detail: human-readable explanation.
        ref_seq: ``seq`` of the refused frame when it could be read, else -1.
    """

    code: ErrorCode
    detail: Text
    ref_seq: int = -1


class Journaled(Base, tag="journaled"):
    """One frame of the relay's journal, sent to a journal subscriber.

    Attributes:
        rseq: the frame's journal number (consecutive over all journaled topics).
        frame: the published frame, unchanged.
    """

    rseq: Count
    frame: bytes


class JournalGap(Base, tag="journal_gap"):
    """Journal numbers ``first``..``last`` were not delivered to this peer and never will be
    (the journal no longer held them when the peer resumed or caught up).

    Attributes:
        first: first journal number lost.
        last: last journal number lost.
        reason: why (``evicted``: the peer fell further behind than the journal holds;
            ``epoch``: the relay restarted, so its earlier frames are gone).
    """

    first: Count
    last: Count
    reason: Name = "evicted"
