"""Wire protocol: every message type round-trips; bad frames (including NaN, infinite or
out-of-range numbers) raise a typed ProtocolError."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from myoreach import protocol as p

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
    p.RobotState(
        x=0.1, y=-0.525, vx=0.01, fx=2.0, mode="open-loop", intent_cls=3, intent_seq=5,
        t_sim=12.5, t_state=1234.5, trial=2, moving_to_start=False, held="",
        limits=["tcp_speed"],
    ),
    p.TrialResult(session_id=1, trial=0, status="stopped",
                  metrics={"smoothness": 0.7, "path_length": 1.1}),
    p.ManualInput(direction=3, effort=0.5),
    p.Estop(reason="clinician"),
    p.Journaled(rseq=17, frame=b"\x81\xa4type\xa9heartbeat"),
    p.JournalGap(first=3, last=9, reason="evicted"),
    p.StartSession(session_id=4, patient_id=2, mode="closed-loop", path="sine1", passes=3,
                   pass_timeout_s=60.0, by="dr_ada"),
    p.SessionStart(session_id=4, patient_id=2, mode="closed-loop", path="sine1", passes=3),
    p.SessionStop(session_id=4, by="dr_ada"),
    p.Pause(session_id=4, reason="the dashboard was lost"),
    p.Resume(session_id=4),
    p.EstopReset(by="dr_ada"),
    p.MoveTo(x=0.0, y=-0.525, by="dr_ada"),
    p.TrialStart(session_id=4, index=1, path="sine1", start_x=-0.2, start_y=-0.525),
    p.TrialEnd(session_id=4, index=1, status="interrupted", reason="the host was lost"),
    p.SessionEnd(session_id=4, status="emergency_stopped", reason="emergency stop"),
    p.SessionState(session_id=4, status="running", patient_id=2, mode="closed-loop",
                   path="sine1", passes=3, trial=1, trial_status="running", progress=0.4,
                   completed=1),
    p.CommandRefused(session_id=4, command="session_start", reason="stop latched"),
    p.HostStatus(session_id=4, state="ready", patient_id=2, message="models: M 3",
                 models={"M": 3}, notes=["M: own"]),
    p.PeerStats(session_id=4, role="host", counters={"chunks": 10, "latency": {"p50": 1.0}}),
    p.EmgDone(session_id=4, samples=6000),
    p.PatientIntent(session_id=4, cls=3, t_session=12.345),
    p.DataGap(session_id=4, stream="emg", first_index=100, n_samples=50, t=1.5,
              duration_s=0.025),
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
        msgspec.msgpack.encode({"type": "nope", "v": 2}),
        msgspec.msgpack.encode({"type": "intent", "v": 2, "cls": "three"}),
        msgspec.msgpack.encode({"type": "heartbeat", "v": 2, "extra": 1}),
        msgspec.msgpack.encode({"type": "hello", "v": 2, "role": "admin", "token": "x"}),
    ],
)
def test_malformed(frame):
    with pytest.raises(p.ProtocolError) as ei:
        p.decode(frame)
    assert ei.value.code == "malformed"


@pytest.mark.parametrize(
    ("message", "field", "value"),
    [
        ("hello", "timeout_s", float("nan")),
        ("hello", "timeout_s", float("inf")),
        ("hello", "timeout_s", -1.0),
        ("robot_state", "x", float("nan")),
        ("robot_state", "vx", float("inf")),
        ("intent", "intensity", float("nan")),
        ("intent", "cls", 9),
        ("emg_chunk", "fs", 0.0),
        ("emg_chunk", "fs", float("nan")),
        ("start_session", "passes", 0),
        ("start_session", "passes", 21),
        ("start_session", "pass_timeout_s", float("inf")),
        ("move_to", "x", float("nan")),
        ("trial_start", "start_y", 1e9),
        ("session_state", "progress", 1.5),
        ("hello", "name", "x" * 65),
    ],
)
def test_non_finite_or_out_of_range_values_are_malformed(message, field, value):
    """The relay decodes every frame: a NaN timeout or position never reaches a process."""
    good = {
        "hello": {"role": "host", "token": "t"},
        "robot_state": {"x": 0.0, "y": -0.5},
        "intent": {"cls": 1, "probabilities": [], "intensity": 0.1},
        "emg_chunk": {"source": "v", "fs": 2000.0, "n_channels": 1, "first_index": 0,
                      "t_first": 0.0, "data": b""},
        "start_session": {"session_id": 1},
        "move_to": {"x": 0.0, "y": -0.5},
        "trial_start": {"session_id": 1, "index": 0, "path": "circle", "start_x": 0.0,
                        "start_y": -0.5},
        "session_state": {"session_id": 1, "status": "running"},
    }[message]
    p.decode(msgspec.msgpack.encode({"type": message, "v": p.PROTOCOL_VERSION, **good}))
    frame = msgspec.msgpack.encode(
        {"type": message, "v": p.PROTOCOL_VERSION, **good, field: value}
    )
    with pytest.raises(p.ProtocolError) as ei:
        p.decode(frame)
    assert ei.value.code == "malformed" and field in ei.value.detail


def test_protocol_statuses_are_the_storage_statuses():
    from typing import get_args

    from myoreach.storage import SESSION_STATUSES, TRIAL_STATUSES

    assert set(get_args(p.SessionStatus)) == set(SESSION_STATUSES)
    assert set(get_args(p.TrialStatus)) == set(TRIAL_STATUSES)


@pytest.mark.parametrize(
    "frame",
    [
        msgspec.msgpack.encode({"type": "heartbeat", "v": 1}),
        # a future version with a field this version does not know
        msgspec.msgpack.encode({"type": "heartbeat", "v": 3, "new_field": 1}),
    ],
)
def test_wrong_version(frame):
    with pytest.raises(p.ProtocolError) as ei:
        p.decode(frame)
    assert ei.value.code == "version"
    assert isinstance(ei.value, ValueError)


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_a_stored_session_event_reads_back_as_its_message(msg):
    """The recorder stores a message's own fields under its tag; the row reads back typed."""
    import json

    from myoreach.live.recording import event_payload

    tag = msgspec.to_builtins(msg)["type"]
    payload = json.loads(json.dumps(event_payload(msg)))  # through the JSON column
    back = p.stored_message(tag, payload)
    assert type(back) is type(msg)
    assert msgspec.structs.asdict(back) == {**msgspec.structs.asdict(msg), "v": back.v,
                                            "t_mono": 0.0, "seq": 0}  # fmt: skip


def test_a_stored_row_that_is_not_a_message_reads_back_as_none():
    assert p.stored_message("started", {"by": "dr_ada"}) is None
    bad_class = {"session_id": 1, "cls": 12, "t_session": 1.0}  # classes are 0..8
    assert p.stored_message("patient_intent", bad_class) is None
    assert p.stored_message("patient_intent", ["not", "a", "dict"]) is None
