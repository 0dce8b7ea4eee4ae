"""Wire protocol: every message type round-trips; bad frames raise a typed ProtocolError."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from myoreach.live import protocol as p

EXAMPLES: list[p.Message] = [
    p.Hello(role="host", token="t0k", name="host-1", subscribe=["emg", "robot.state"]),
    p.Welcome(peer_id=3, heartbeat_s=0.05, timeout_s=0.15, max_frame_bytes=1 << 20),
    p.Subscribe(topics=["intent"]),
    p.Heartbeat(),
    p.ErrorReply(code="oversized", detail="too big", ref_seq=7),
    p.PeerStatus(peer_id=2, role="robot", name="ur5", alive=False),
    p.RelayStats(frames_in=10, frames_forwarded=8, frames_rejected=2, frames_dropped=0, peers=3),
    p.EmgChunk.from_array(
        np.arange(22, dtype=np.float32).reshape(2, 11),
        source="replay",
        fs=2000.0,
        first_index=450,
        t_first=0.225,
    ),
    p.Intent(
        cls=3,
        probabilities=[0.0, 0.1, 0.0, 0.9] + [0.0] * 5,
        intensity=0.4,
        window_end_index=449,
        region="R",
        stamps={"window": 1.5, "classify": 1.502},
    ),
    p.RobotState(x=0.1, y=-0.525, vx=0.01, fx=2.0, mode="open-loop", intent_cls=3, intent_seq=5),
    p.SessionEvent(session_id=1, kind="trial_start", detail="circle"),
    p.TrialResult(session_id=1, trial=0, metrics={"smoothness": 0.7, "path_length": 1.1}),
    p.ManualInput(direction=3, effort=0.5),
    p.Estop(reason="clinician"),
]


def test_examples_cover_every_message_type():
    union_types = set(p.Message.__args__)  # type: ignore[attr-defined]
    assert {type(m) for m in EXAMPLES} == union_types


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    msg.seq = 41
    msg.t_mono = 123.25
    out = p.decode(p.encode(msg))
    assert type(out) is type(msg)
    assert out == msg
    assert out.v == p.PROTOCOL_VERSION and out.seq == 41 and out.t_mono == 123.25


def test_emg_samples_survive_bit_exact():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1e-4, size=(100, 11)).astype(np.float32)
    chunk = p.decode(
        p.encode(p.EmgChunk.from_array(x, source="v", fs=2000.0, first_index=0, t_first=0.0))
    )
    assert isinstance(chunk, p.EmgChunk)
    assert chunk.n_samples == 100
    np.testing.assert_array_equal(chunk.samples(), x)


def test_emg_ragged_payload_is_protocol_error():
    chunk = p.EmgChunk(
        source="v", fs=2000.0, n_channels=11, first_index=0, t_first=0.0, data=b"\x00" * 45
    )
    with pytest.raises(p.ProtocolError) as ei:
        chunk.samples()
    assert ei.value.code == "malformed"


def test_topics():
    assert p.topic_of(EXAMPLES[7]) == "emg"
    assert p.topic_of(EXAMPLES[8]) == "intent"
    assert p.topic_of(p.Heartbeat()) is None
    assert len(set(p.TOPICS)) == len(p.TOPICS)


@pytest.mark.parametrize(
    "frame",
    [
        b"",
        b"\xc1garbage",
        msgspec.msgpack.encode([1, 2, 3]),
        msgspec.msgpack.encode({"type": "nope", "v": 1}),
        msgspec.msgpack.encode({"type": "intent", "v": 1, "cls": "three"}),
        msgspec.msgpack.encode({"type": "heartbeat", "v": 1, "extra": 1}),
        msgspec.msgpack.encode({"type": "hello", "v": 1, "role": "admin", "token": "x"}),
    ],
)
def test_malformed(frame):
    with pytest.raises(p.ProtocolError) as ei:
        p.decode(frame)
    assert ei.value.code == "malformed"


@pytest.mark.parametrize(
    "frame",
    [
        msgspec.msgpack.encode({"type": "heartbeat", "v": 2}),
        # a future version with a field this version does not know
        msgspec.msgpack.encode({"type": "heartbeat", "v": 2, "new_field": 1}),
    ],
)
def test_wrong_version(frame):
    with pytest.raises(p.ProtocolError) as ei:
        p.decode(frame)
    assert ei.value.code == "version"
    assert isinstance(ei.value, ValueError)
