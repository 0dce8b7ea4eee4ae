"""The relay's journal over real WebSockets: a lossless subscriber resumes after a link loss,
what is really gone arrives as an exact gap, and hello values are validated."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable

import pytest
from websockets.asyncio.client import connect

from myoreach import protocol as p
from myoreach.live.journal import Journal
from myoreach.live.peer import Peer, PeerAuthError
from myoreach.live.relay import Relay

from .conftest import TOKEN


def run(coro: Awaitable[object]) -> object:
    return asyncio.run(asyncio.wait_for(coro, 60))  # type: ignore[arg-type]


def chunk(i: int) -> p.EmgChunk:
    return p.EmgChunk.from_array([[float(i)] * 11] * 10, source="t", fs=2000.0,
                                 first_index=10 * i, t_first=i * 0.005)  # fmt: skip


async def take(peer: Peer, n: int, kinds: tuple[type, ...], timeout: float = 20.0) -> list:
    got: list = []
    async with asyncio.timeout(timeout):
        while len(got) < n:
            m = await peer.recv()
            if isinstance(m, kinds):
                got.append(m)
    return got


def test_journal_ring_numbers_evicts_oldest_and_bounds_bytes():
    j = Journal(max_frames=4, max_bytes=10)
    assert [j.append("emg", b"ab") for _ in range(5)] == [0, 1, 2, 3, 4]
    assert (j.first, j.next, len(j)) == (1, 5, 4)  # frame 0 evicted by the frame bound
    assert j.get(0) is None and j.get(1).rseq == 1  # type: ignore[union-attr]
    j.append("emg", b"x" * 9)  # 9 + 2 + 2 + 2 > 10 bytes: oldest evicted until it fits
    assert j.bytes <= 10 and j.first == 5 and [e.rseq for e in j.entries(0)] == [5]
    with pytest.raises(ValueError):
        Journal(max_frames=0)


def test_lossless_subscriber_resumes_after_a_link_loss_without_loss_or_duplicate(live_settings):
    """The recorder's link drops mid-stream (the relay closes it); it reconnects and the
    relay resends, from its journal, every frame after the last one it received."""
    n = 300

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=2.0)
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=["emg"], timeout_s=2.0,
                       lossless=True)  # fmt: skip
            tasks = [tg.create_task(x.run()) for x in (sensor, rec)]
            await sensor.wait_connected()
            await rec.wait_connected()
            got = []
            for i in range(n):
                sensor.publish(chunk(i))
                if i == n // 3:
                    await asyncio.sleep(0.05)
                    got += await take(rec, 5, (p.EmgChunk,))
                    assert rec._ws is not None
                    await rec._ws.close()  # the link is lost with frames in flight
                await asyncio.sleep(0.001)
            got += await take(rec, n - len(got), (p.EmgChunk,))
            await asyncio.sleep(0.2)
            extra = [m for m in iter(rec.recv_nowait, None) if isinstance(m, p.EmgChunk)]
            for t in tasks:
                t.cancel()
            return got + extra, rec.connections, rec.journal_gaps, relay.counters.journal_lost

    got, connections, gaps, lost = run(go())
    assert connections == 2
    assert [c.first_index for c in got] == [10 * i for i in range(n)]  # all, once, in order
    assert gaps == 0 and lost == 0


def test_frames_gone_from_the_journal_arrive_as_an_exact_gap(live_settings):
    """A subscriber that comes back after the journal dropped what it missed is told which
    journal numbers are gone, then gets the rest."""
    s = live_settings.model_copy(update={"journal_frames": 20})

    async def go():
        async with Relay(s).running() as relay, asyncio.TaskGroup() as tg:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=2.0)
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=["emg"], timeout_s=2.0,
                       lossless=True, reconnect=False)  # fmt: skip
            t_sensor = tg.create_task(sensor.run())
            t_rec = tg.create_task(rec.run())
            await sensor.wait_connected()
            await rec.wait_connected()
            sensor.publish(chunk(0))
            first = await take(rec, 1, (p.EmgChunk,))
            last = rec.last_rseq
            assert rec._ws is not None
            await rec._ws.close()
            await t_rec
            for i in range(1, 60):  # 59 frames while it is away: the journal keeps 20
                sensor.publish(chunk(i))
            await asyncio.sleep(0.3)
            rec.reconnect = True
            t_rec = tg.create_task(rec.run())
            gap = (await take(rec, 1, (p.JournalGap,)))[0]
            rest = await take(rec, 1, (p.EmgChunk,))
            while rest[-1].first_index < 590:
                rest += await take(rec, 1, (p.EmgChunk,))
            for t in (t_sensor, t_rec):
                t.cancel()
            return first, last, gap, rest, relay.counters.journal_lost, rec.journal_gaps

    first, last, gap, rest, lost, gaps = run(go())
    assert first[0].first_index == 0
    assert gap.first == last + 1 and gap.reason == "evicted"
    # what it gets is the journal's contiguous tail, up to the last chunk
    k = rest[0].first_index // 10
    assert 30 < k < 60
    assert [c.first_index for c in rest] == [10 * i for i in range(k, 60)]
    # every journal number between the last received and the first resent is reported
    assert gap.last - gap.first + 1 == lost == gaps >= k - 1


def test_a_restarted_relay_is_a_gap_of_another_epoch(live_settings):
    async def go():
        relay1 = Relay(live_settings)
        async with relay1.running(), asyncio.TaskGroup() as tg:
            s2 = live_settings.model_copy(update={"relay_port": relay1.port})
            rec = Peer(relay1.url, "recorder", TOKEN, subscribe=["emg"], timeout_s=0.5,
                       lossless=True)  # fmt: skip
            sensor = Peer(relay1.url, "sensor", TOKEN, timeout_s=0.5)
            tasks = [tg.create_task(x.run()) for x in (rec, sensor)]
            await rec.wait_connected()
            await sensor.wait_connected()
            sensor.publish(chunk(0))
            await take(rec, 1, (p.EmgChunk,))
            epoch1 = rec.epoch
            await relay1.stop()
            async with Relay(s2).running():
                gap = (await take(rec, 1, (p.JournalGap,)))[0]
                await sensor.wait_connected(10)
                sensor.publish(chunk(1))
                after = await take(rec, 1, (p.EmgChunk,))
            for t in tasks:
                t.cancel()
            return epoch1, rec.epoch, gap, after

    epoch1, epoch2, gap, after = run(go())
    assert epoch1 and epoch2 and epoch1 != epoch2
    assert gap.reason == "epoch"
    assert after[0].first_index == 10


@pytest.mark.parametrize(
    ("hello", "why"),
    [
        ({"subscribe": ["emg", "no-such-topic"]}, "unknown topics"),
        ({"name": "x" * 200}, "name"),
        ({"timeout_s": float("nan")}, "timeout_s"),
    ],
)
def test_bad_hello_values_are_refused(live_settings, hello, why):
    import msgspec

    async def go():
        async with Relay(live_settings).running() as relay, connect(relay.url) as ws:
            frame = {"type": "hello", "v": p.PROTOCOL_VERSION, "role": "recorder",
                     "token": TOKEN, **hello}  # fmt: skip
            await ws.send(msgspec.msgpack.encode(frame))
            reply = p.decode(await ws.recv())
            return reply, relay.peers

    reply, peers = run(go())
    assert isinstance(reply, p.ErrorReply) and why in reply.detail
    assert peers == []


def test_auth_error_is_not_retried(live_settings):
    async def go():
        async with Relay(live_settings).running() as relay:
            with pytest.raises(PeerAuthError):
                await Peer(relay.url, "recorder", "wrong", lossless=True).run()

    run(go())
