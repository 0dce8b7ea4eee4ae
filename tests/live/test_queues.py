"""Subscriber queue policies of the relay."""

from __future__ import annotations

import asyncio

import pytest

from myoreach.live.queues import OutboundQueue, QueueClosedError


def test_latest_wins_keeps_one_frame_per_topic():
    async def go():
        q = OutboundQueue("latest", 8)
        for i in range(5):
            await q.put("robot.state", b"s%d" % i)
        await q.put("intent", b"i0")
        await q.put_control(b"hb")
        out = [await q.get() for _ in range(3)]
        return out, q.dropped, len(q)

    out, dropped, left = asyncio.run(go())
    assert out == [b"hb", b"s4", b"i0"]  # control first, then topics in arrival order
    assert dropped == 4 and left == 0


def test_drop_oldest_bounded():
    async def go():
        q = OutboundQueue("drop_oldest", 3)
        for i in range(5):
            await q.put("emg", bytes([i]))
        return [await q.get() for _ in range(3)], q.dropped

    out, dropped = asyncio.run(go())
    assert out == [b"\x02", b"\x03", b"\x04"] and dropped == 2


def test_lossless_applies_backpressure_and_loses_nothing():
    async def go():
        q = OutboundQueue("lossless", 2)
        await q.put("emg", b"a")
        await q.put("emg", b"b")
        blocked = asyncio.create_task(q.put("emg", b"c"))
        await asyncio.sleep(0.02)
        was_blocked = not blocked.done()
        first = await q.get()
        await asyncio.wait_for(blocked, 1.0)
        rest = [await q.get(), await q.get()]
        return was_blocked, [first, *rest], q.dropped

    was_blocked, out, dropped = asyncio.run(go())
    assert was_blocked
    assert out == [b"a", b"b", b"c"] and dropped == 0


def test_close_releases_waiting_producer():
    async def go():
        q = OutboundQueue("lossless", 1)
        await q.put("emg", b"a")
        blocked = asyncio.create_task(q.put("emg", b"b"))
        await asyncio.sleep(0.01)
        await q.close()
        with pytest.raises(QueueClosedError):
            await asyncio.wait_for(blocked, 1.0)
        with pytest.raises(QueueClosedError):
            await q.get()

    asyncio.run(go())


def test_bad_maxsize():
    with pytest.raises(ValueError, match="maxsize"):
        OutboundQueue("lossless", 0)


def test_topic_policy_overrides_role_policy():
    async def go():
        q = OutboundQueue("drop_oldest", 2, {"robot.state": "latest", "emg": "lossless"})
        for i in range(3):
            await q.put("robot.state", b"s%d" % i)
        await q.put("emg", b"e0")
        await q.put("emg", b"e1")
        blocked = asyncio.create_task(q.put("emg", b"e2"))
        await asyncio.sleep(0.01)
        was_blocked = not blocked.done()
        out = [await q.get() for _ in range(2)]
        await asyncio.wait_for(blocked, 1.0)
        out += [await q.get() for _ in range(2)]
        return was_blocked, out

    was_blocked, out = asyncio.run(go())
    assert was_blocked
    assert out == [b"e0", b"e1", b"e2", b"s2"]
