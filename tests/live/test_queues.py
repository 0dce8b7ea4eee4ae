"""Subscriber queue policies of the relay: bounded, never waiting, urgent topics first."""

from __future__ import annotations

import asyncio

import pytest

from myoreach.live.queues import URGENT_TOPICS, OutboundQueue, QueueClosedError


def _drain(q: OutboundQueue) -> list[bytes]:
    out = []
    while (frame := q.get_nowait()) is not None:
        out.append(frame)
    return out


def test_latest_wins_keeps_one_frame_per_topic():
    q = OutboundQueue("latest", 8)
    for i in range(5):
        q.put("robot.state", b"s%d" % i)
    q.put("intent", b"i0")
    q.put_control(b"hb")
    assert _drain(q) == [b"hb", b"s4", b"i0"]  # control first, then topics in arrival order
    assert q.dropped == 4 and len(q) == 0


def test_drop_oldest_bounded():
    q = OutboundQueue("drop_oldest", 3)
    for i in range(5):
        q.put("emg", bytes([i]))
    assert _drain(q) == [b"\x02", b"\x03", b"\x04"] and q.dropped == 2


def test_urgent_topics_go_ahead_of_a_full_bulk_queue_in_order():
    """An e-stop and the commands that hold the arm never wait behind bulk data."""
    assert "estop" in URGENT_TOPICS
    q = OutboundQueue("drop_oldest", 4)
    for i in range(4):
        q.put("emg", b"e%d" % i)
    q.put("intent", b"i0")  # the FIFO is full: the oldest EMG goes
    q.put("session.event", b"pause", urgent=True)
    q.put("estop", b"stop")
    q.put_control(b"hb")
    assert _drain(q) == [b"hb", b"pause", b"stop", b"e1", b"e2", b"e3", b"i0"]
    assert q.dropped == 1


def test_put_never_waits_and_get_waits_for_a_frame():
    async def go() -> tuple[bool, bytes]:
        q = OutboundQueue("drop_oldest", 1)
        getter = asyncio.create_task(q.get())
        await asyncio.sleep(0.01)
        waiting = not getter.done()
        for i in range(1000):  # a publisher far faster than the subscriber: no await at all
            q.put("emg", b"%d" % i)
        return waiting, await asyncio.wait_for(getter, 1.0)

    waiting, frame = asyncio.run(go())
    assert waiting and frame in (b"0", b"999")


def test_close_releases_a_waiting_consumer_and_refuses_producers():
    async def go() -> None:
        q = OutboundQueue("drop_oldest", 1)
        getter = asyncio.create_task(q.get())
        await asyncio.sleep(0.01)
        q.close()
        with pytest.raises(QueueClosedError):
            await asyncio.wait_for(getter, 1.0)
        with pytest.raises(QueueClosedError):
            q.put("emg", b"a")
        q.put_control(b"hb")  # a control frame to a closed queue is dropped silently
        with pytest.raises(QueueClosedError):
            q.get_nowait()

    asyncio.run(go())


def test_bad_maxsize_or_policy():
    with pytest.raises(ValueError, match="maxsize"):
        OutboundQueue("drop_oldest", 0)
    with pytest.raises(ValueError, match="policy"):
        OutboundQueue("lossless", 4)  # type: ignore[arg-type]


def test_topic_policy_overrides_role_policy():
    q = OutboundQueue("drop_oldest", 2, {"robot.state": "latest"})
    for i in range(3):
        q.put("robot.state", b"s%d" % i)
    for i in range(3):
        q.put("emg", b"e%d" % i)
    assert _drain(q) == [b"e1", b"e2", b"s2"]
