"""The relay over real WebSockets on 127.0.0.1 (ephemeral ports)."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

import msgspec
import pytest
from pydantic import SecretStr
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from myoreach import protocol as p
from myoreach.live.peer import Peer, PeerAuthError
from myoreach.live.relay import Relay, RelayConfigError

from .conftest import TOKEN


def run(coro: Awaitable[object]) -> object:
    return asyncio.run(asyncio.wait_for(coro, 30))  # type: ignore[arg-type]


async def until(pred: Callable[[], bool], timeout: float = 5.0) -> None:
    async with asyncio.timeout(timeout):
        while not pred():
            await asyncio.sleep(0.005)


async def recv_type(peer: Peer, kind: type, timeout: float = 5.0) -> p.Message:
    async with asyncio.timeout(timeout):
        while True:
            msg = await peer.recv()
            if isinstance(msg, kind):
                return msg


def make_peer(relay: Relay, role: str, subscribe=(), token: str = TOKEN, **kw) -> Peer:
    return Peer(relay.url, role, token, subscribe=subscribe, timeout_s=0.6, **kw)  # type: ignore[arg-type]


def test_relay_requires_a_token(live_settings):
    with pytest.raises(RelayConfigError, match="STATION_TOKEN"):
        Relay(live_settings.model_copy(update={"station_token": SecretStr("")}))


def test_forward_to_subscribers_only(live_settings):
    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            host = make_peer(relay, "host")
            robot = make_peer(relay, "robot", subscribe=["intent"])
            dash = make_peer(relay, "dashboard", subscribe=["robot.state"])
            tasks = [tg.create_task(x.run()) for x in (host, robot, dash)]
            for x in (host, robot, dash):
                await x.wait_connected()
            sent = p.Intent(cls=2, probabilities=[0.0, 0.0, 1.0] + [0.0] * 6, intensity=0.3)
            host.publish(sent)
            got = await recv_type(robot, p.Intent)
            await asyncio.sleep(0.1)
            dash_msgs = [m for m in iter(dash.recv_nowait, None) if isinstance(m, p.Intent)]
            for t in tasks:
                t.cancel()
            return sent, got, dash_msgs, robot.peer_id, host.peer_id

    sent, got, dash_msgs, robot_id, host_id = run(go())
    assert got == sent  # same fields, same seq and t_mono as the sender stamped
    assert got.seq == 1  # seq 0 was the hello
    assert dash_msgs == []
    assert robot_id != host_id


def test_bad_token_is_refused(live_settings):
    async def go():
        async with Relay(live_settings).running() as relay:
            intruder = make_peer(relay, "host", token="wrong", reconnect=False)
            with pytest.raises(PeerAuthError, match="unauthenticated"):
                await intruder.run()
            return relay.counters.rejected_by_code, relay.peers

    by_code, peers = run(go())
    assert by_code == {"unauthenticated": 1}
    assert peers == []


def test_first_frame_must_be_hello(live_settings):
    async def go():
        async with Relay(live_settings).running() as relay, connect(relay.url) as ws:
            await ws.send(p.encode(p.Intent(cls=1, probabilities=[], intensity=0.0)))
            reply = p.decode(await ws.recv())
            with pytest.raises(ConnectionClosed):
                await ws.recv()
            return reply, ws.close_code

    reply, code = run(go())
    assert isinstance(reply, p.ErrorReply) and reply.code == "unauthenticated"
    assert code == 1008


def test_bad_frames_rejected_while_stream_runs(live_settings):
    """Garbage, oversized, wrong-version, text and forbidden frames get error replies and are
    dropped; the stream between the other peers continues and loses nothing."""
    n = 200

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            sensor = make_peer(relay, "sensor")
            recorder = make_peer(relay, "recorder", subscribe=["emg", "intent"])
            rogue = make_peer(relay, "sensor", name="rogue")
            tasks = [tg.create_task(x.run()) for x in (sensor, recorder, rogue)]
            for x in (sensor, recorder, rogue):
                await x.wait_connected()

            async def stream() -> None:
                for i in range(n):
                    sensor.publish(
                        p.EmgChunk.from_array(
                            [[float(i)] * 11] * 10,
                            source="t",
                            fs=2000.0,
                            first_index=10 * i,
                            t_first=i * 0.005,
                        )
                    )
                    await asyncio.sleep(0.001)

            streamer = tg.create_task(stream())
            bad = [
                b"\x00garbage\xff",
                b"x" * (live_settings.max_frame_bytes + 1),
                msgspec.msgpack.encode({"type": "heartbeat", "v": 99, "seq": 5}),
                p.encode(p.Intent(cls=1, probabilities=[], intensity=0.0, seq=77)),  # forbidden
            ]
            for frame in bad:
                rogue.publish_frame(frame)
                await asyncio.sleep(0.01)
            # a text frame, sent on the rogue's raw socket
            assert rogue._ws is not None
            await rogue._ws.send("hello?")
            await until(lambda: len(rogue.errors) >= 5)
            await streamer
            got: list[p.EmgChunk] = []
            async with asyncio.timeout(10):
                while len(got) < n:
                    m = await recorder.recv()
                    if isinstance(m, p.EmgChunk):
                        got.append(m)
            rogue_alive = rogue.connected and rogue.connections == 1
            for t in tasks:
                t.cancel()
            return [e.code for e in rogue.errors], got, rogue_alive, relay.counters

    codes, got, rogue_alive, counters = run(go())
    assert sorted(codes) == sorted(["malformed", "oversized", "version", "forbidden", "malformed"])
    assert [c.first_index for c in got] == [10 * i for i in range(n)]
    assert all(c.samples()[0, 0] == i for i, c in enumerate(got))
    assert rogue_alive  # bad frames are dropped, the connection stays
    assert counters.frames_rejected == 5


def test_silent_peer_times_out_and_is_announced(live_settings):
    s = live_settings.model_copy(update={"heartbeat_timeout_s": 0.15})

    async def go():
        async with Relay(s).running() as relay, asyncio.TaskGroup() as tg:
            robot = make_peer(relay, "robot", subscribe=["presence"])
            task = tg.create_task(robot.run())
            await robot.wait_connected()
            async with connect(relay.url) as ws:  # a host that says hello, then hangs
                await ws.send(p.encode(p.Hello(role="host", token=TOKEN, subscribe=[])))
                assert isinstance(p.decode(await ws.recv()), p.Welcome)
                joined = await recv_type(robot, p.PeerStatus)
                assert robot.alive("host")
                left = await recv_type(robot, p.PeerStatus, timeout=3.0)
                code = ws.close_code
                if code is None:
                    try:
                        while True:
                            await ws.recv()
                    except ConnectionClosed:
                        code = ws.close_code
            task.cancel()
            return joined, left, code, robot.alive("host")

    joined, left, code, host_alive = run(go())
    assert joined.alive and joined.role == "host"
    assert not left.alive and left.peer_id == joined.peer_id
    assert code == 4000
    assert not host_alive


def test_peer_reconnects_and_resumes(live_settings):
    async def go():
        relay1 = Relay(live_settings)
        async with relay1.running():
            port = relay1.port
            url = relay1.url
            s2 = live_settings.model_copy(update={"relay_port": port})
            host = Peer(url, "host", TOKEN, timeout_s=0.3)
            robot = Peer(url, "robot", TOKEN, subscribe=["intent"], timeout_s=0.3)
            async with asyncio.TaskGroup() as tg:
                tasks = [tg.create_task(x.run()) for x in (host, robot)]
                await host.wait_connected()
                await robot.wait_connected()
                host.publish(p.Intent(cls=1, probabilities=[], intensity=0.1))
                first = await recv_type(robot, p.Intent)
                # relay goes away (crash/restart) ...
                await relay1.stop()
                await until(lambda: not host.connected and not robot.connected)
                host.publish(p.Intent(cls=5, probabilities=[], intensity=0.2))  # while down
                async with Relay(s2).running():
                    await host.wait_connected(10)
                    await robot.wait_connected(10)
                    second = await recv_type(robot, p.Intent)
                    host.publish(p.Intent(cls=7, probabilities=[], intensity=0.3))
                    third = await recv_type(robot, p.Intent)
                for t in tasks:
                    t.cancel()
            return first, second, third, host.connections, robot.connections

    first, second, third, nh, nr = run(go())
    assert (first.cls, second.cls, third.cls) == (1, 5, 7)
    assert first.seq < second.seq < third.seq  # numbering continues across reconnections
    assert nh == 2 and nr == 2


def test_peer_may_ask_for_a_longer_timeout_within_bounds(live_settings):
    s = live_settings.model_copy(update={"heartbeat_timeout_s": 0.15})

    async def welcome(relay, asked):
        async with connect(relay.url) as ws:
            await ws.send(p.encode(p.Hello(role="recorder", token=TOKEN, timeout_s=asked)))
            return p.decode(await ws.recv()).timeout_s

    async def go():
        async with Relay(s).running() as relay:
            return [await welcome(relay, t) for t in (0.0, 0.05, 0.5, 100.0)]

    assert run(go()) == [0.15, 0.15, 0.5, 10.0]
