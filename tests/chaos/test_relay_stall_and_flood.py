"""The relay against peers that misbehave: a lossless subscriber that heart-beats and never
reads, a display that never reads, a sensor that floods. No subscriber delays another: the
e-stop reaches the robot within 50 ms (p99) throughout, publishers never wait, the stalled
lossless subscriber is disconnected after its bounded lag and its loss is counted."""

from __future__ import annotations

import asyncio
import contextlib
import os
import sys
from collections.abc import Iterator

import numpy as np
import pytest
from pydantic import SecretStr
from websockets.asyncio.client import connect

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.priority import set_nice
from myoreach.live.relay import Relay
from myoreach.live.settings import LiveSettings

pytestmark = pytest.mark.slow

TOKEN = "stall-token"
CHUNK = np.zeros((50, 11), dtype=np.float32)


def settings(tmp_path, **kw) -> LiveSettings:  # type: ignore[no-untyped-def]
    return LiveSettings(data_dir=tmp_path, relay_port=0, station_token=SecretStr(TOKEN),
                        **kw)  # fmt: skip


async def stalled(url: str, role: str, topics: list[str], journal: bool) -> None:
    """Says hello, keeps heart-beating, never reads a frame (its TCP window fills)."""
    async with connect(url, max_queue=1, ping_interval=None) as ws:
        await ws.send(p.encode(p.Hello(role=role, token=TOKEN, name="stalled", subscribe=topics,
                                       journal=journal, timeout_s=10.0)))  # fmt: skip
        while True:
            await ws.send(p.encode(p.Heartbeat()))
            await asyncio.sleep(0.2)


async def stream(sensor: Peer, rate_hz: float, n: int) -> None:
    for i in range(n):
        sensor.publish(p.EmgChunk.from_array(CHUNK, source="t", fs=2000.0, first_index=50 * i,
                                             t_first=0.025 * i))  # fmt: skip
        await asyncio.sleep(1 / rate_hz)


async def estop_latencies(relay: Relay, n: int, rest_s: float = 0.1) -> tuple[list[float], int]:
    """``n`` e-stops and session events from a dashboard, received by a robot: delivery
    latency [ms] of each e-stop; how many session events arrived."""
    robot = Peer(relay.url, "robot", TOKEN, subscribe=["estop", "session.event"], timeout_s=5)
    dash = Peer(relay.url, "dashboard", TOKEN, timeout_s=5)
    tasks = [asyncio.create_task(x.run()) for x in (robot, dash)]
    await robot.wait_connected()
    await dash.wait_connected()
    lat: list[float] = []
    events = 0
    try:
        for _ in range(n):
            dash.publish(p.Pause(session_id=1, reason="test"))
            dash.publish(p.Estop(reason="test"))
            async with asyncio.timeout(5):
                while True:
                    m = await robot.recv()
                    if isinstance(m, p.Pause):
                        events += 1
                    if isinstance(m, p.Estop):
                        lat.append((p.now() - m.t_mono) * 1e3)
                        break
            await asyncio.sleep(rest_s)
    finally:
        for t in tasks:
            t.cancel()
    return lat, events


def test_a_stalled_lossless_subscriber_delays_nobody_and_is_cut_off(tmp_path) -> None:
    """The issue's reproduction: a peer that says hello as ``recorder`` on the session
    topics, heart-beats and never reads. Before, every session publisher blocked and an
    e-stop took 48 s; now it is delivered at once, and the stalled peer is disconnected once
    its lag passes the bound."""

    async def go():
        s = settings(tmp_path, journal_max_lag_s=3.0)
        async with Relay(s).running() as relay:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=5)
            tasks = [asyncio.create_task(sensor.run())]
            await sensor.wait_connected()
            tasks.append(asyncio.create_task(
                stalled(relay.url, "recorder", ["session.event", "estop", "emg"], True)))
            tasks.append(asyncio.create_task(
                stalled(relay.url, "dashboard", ["session.event", "estop", "emg"], False)))
            await asyncio.sleep(0.3)
            tasks.append(asyncio.create_task(stream(sensor, 400.0, 4000)))  # 10x real time
            lat, events = await estop_latencies(relay, 50)
            for _ in range(100):  # the lossless one is cut off after its bounded lag
                if relay.counters.journal_dropped_peers:
                    break
                await asyncio.sleep(0.1)
            outbox = len(sensor._outbox)
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            return lat, events, relay.counters, outbox

    lat, events, counters, outbox = asyncio.run(go())
    assert len(lat) == 50 and events == 50
    p99 = float(np.percentile(lat, 99))
    print(f"e-stop delivery with stalled subscribers: p50 {np.median(lat):.2f} ms, "
          f"p99 {p99:.2f} ms")
    assert p99 <= 50.0
    assert counters.journal_dropped_peers == 1  # disconnected, and counted
    assert outbox < 100  # the sensor's frames never waited for anybody


FLOODER = """
import asyncio, sys
import numpy as np
from websockets.asyncio.client import connect
from myoreach import protocol as p

async def main(url: str, token: str) -> None:
    chunk = np.zeros((50, 11), dtype=np.float32)
    async with connect(url, ping_interval=None) as ws:
        await ws.send(p.encode(p.Hello(role="sensor", token=token, name="flood", subscribe=[],
                                       journal=False, timeout_s=10.0)))
        print("flooding", flush=True)
        i = 0
        while True:  # as fast as the socket takes them
            m = p.EmgChunk.from_array(chunk, source="t", fs=2000.0, first_index=50 * i,
                                      t_first=0.025 * i)
            m.seq, m.t_mono = i, p.now()
            await ws.send(p.encode(m))
            i += 1

asyncio.run(main(sys.argv[1], sys.argv[2]))
"""


@contextlib.contextmanager
def station_priority() -> Iterator[str]:
    """This process at the relay's and the robot's nice value (``LiveSettings.realtime_nice``)
    while the block runs, as they are in the station, then back. Yields the priority line."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    line = set_nice(LiveSettings().realtime_nice)
    try:
        yield line
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)  # raising a nice value is always allowed


def test_a_flooding_sensor_cannot_hold_the_estop_back(tmp_path) -> None:
    """A sensor process sends EMG as fast as its socket takes it: the e-stop still arrives
    within 50 ms, the journal stays within its bound, and a lossless subscriber that falls out
    of it is told exactly which frames it lost.

    The flooder is its own process at the normal priority; the relay, the robot peer and the
    dashboard peer run here at the station's real-time priority, as the relay and the robot
    do in the station (``myoreach.live.priority``), so a busy machine measures the relay's
    queues, not the kernel's share of one over-committed core.
    """

    async def go():
        s = settings(tmp_path, journal_frames=2000, journal_bytes=4 << 20)
        async with Relay(s).running() as relay:
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=["emg"], timeout_s=10,
                       lossless=True, inbox_size=64)  # fmt: skip
            tasks = [asyncio.create_task(rec.run())]
            await rec.wait_connected()

            async def slow_reader() -> None:  # a recorder that takes 2 ms per frame
                while True:
                    await rec.recv()
                    await asyncio.sleep(0.002)

            tasks.append(asyncio.create_task(slow_reader()))
            flooder = await asyncio.create_subprocess_exec(
                sys.executable, "-c", FLOODER, relay.url, TOKEN, stdout=asyncio.subprocess.PIPE
            )
            try:
                assert flooder.stdout is not None
                async with asyncio.timeout(60):
                    assert b"flooding" in await flooder.stdout.readline()
                    while relay.counters.frames_in < 3000:  # the journal (2000) has overflowed
                        await asyncio.sleep(0.05)
                frames_before = relay.counters.frames_in
                lat, _ = await estop_latencies(relay, 30, rest_s=0.05)
                flood = relay.counters.frames_in - frames_before
                journal = (len(relay.journal), relay.journal.bytes)
                assert flooder.returncode is None, "the flooder stopped during the e-stops"
            finally:
                flooder.kill()
                await flooder.wait()
            for _ in range(600):  # it hears of the gap once it has read what it holds
                if rec.journal_gaps:
                    break
                await asyncio.sleep(0.05)
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            with contextlib.suppress(Exception):
                await relay.stop()
            return lat, flood, journal, rec.journal_gaps, relay.counters

    with station_priority() as priority:
        lat, flood, (frames, size), gaps, counters = asyncio.run(go())
    p99 = float(np.percentile(lat, 99))
    print(f"e-stop delivery during a flood of {flood} chunks: p50 {np.median(lat):.2f} ms, "
          f"p99 {p99:.2f} ms ({priority})")  # fmt: skip
    assert flood > 1000, "the e-stops were not measured during a flood"
    assert len(lat) == 30 and p99 <= 50.0, priority
    assert frames <= 2000 and size <= 4 << 20
    assert gaps > 0 and counters.journal_lost >= gaps  # the loss is known, not silent
