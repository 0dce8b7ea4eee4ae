"""Benchmark of the relay's one-hop latency on loopback, against a bare WebSocket forwarder.

The relay (or the baseline: a WebSocket server forwarding every frame to the other clients,
with no authentication, validation or queues) runs in its own process. In this process a
publisher sends ``n`` EMG chunks of ``(samples, 11)`` float32 at ``rate``; a subscriber
stamps each arrival. One-hop latency = arrival ``time.monotonic()`` minus the ``t_mono``
the publisher stamped (CLOCK_MONOTONIC is shared between processes).
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import time
from dataclasses import dataclass
from multiprocessing.queues import Queue as MpQueue
from typing import Any

import numpy as np
from pydantic import SecretStr
from websockets.asyncio.client import ClientConnection, connect
from websockets.asyncio.server import ServerConnection, serve

from myoreach import protocol as p
from myoreach.live.relay import Relay
from myoreach.live.settings import LiveSettings

_TOKEN = "bench-token"


@dataclass(frozen=True)
class LatencyResult:
    """Latency figures of one run [ms]; ``received`` of ``sent`` frames arrived."""

    name: str
    sent: int
    received: int
    p50_ms: float
    p99_ms: float
    max_ms: float


def _relay_process(port_q: MpQueue[Any]) -> None:
    async def main() -> None:
        settings = LiveSettings(relay_port=0, station_token=SecretStr(_TOKEN), queue_size=4096)
        async with Relay(settings).running() as relay:
            port_q.put(relay.port)
            await asyncio.Future()

    asyncio.run(main())


def _bare_process(port_q: MpQueue[Any]) -> None:
    clients: set[ServerConnection] = set()

    async def handler(ws: ServerConnection) -> None:
        clients.add(ws)
        try:
            async for frame in ws:
                for other in list(clients):
                    if other is not ws:
                        await other.send(frame)
        finally:
            clients.discard(ws)

    async def main() -> None:
        async with serve(handler, "127.0.0.1", 0, ping_interval=None, compression=None) as srv:
            port_q.put(int(srv.sockets[0].getsockname()[1]))
            await asyncio.Future()

    asyncio.run(main())


async def _measure(
    name: str, url: str, hello: bool, n: int, rate: float, samples: int
) -> LatencyResult:
    chunk = np.zeros((samples, 11), dtype=np.float32)
    lat: list[float] = []
    opts: dict[str, Any] = {"ping_interval": None, "compression": None}
    async with connect(url, **opts) as pub, connect(url, **opts) as sub:
        if hello:
            await pub.send(p.encode(p.Hello(role="sensor", token=_TOKEN)))
            await sub.send(p.encode(p.Hello(role="recorder", token=_TOKEN, subscribe=["emg"])))
            await pub.recv()
            await sub.recv()

        async def receive() -> None:
            while len(lat) < n:
                frame = await sub.recv()
                t = time.monotonic()
                msg = p.decode(frame)  # type: ignore[arg-type]
                if isinstance(msg, p.EmgChunk):
                    lat.append(t - msg.t_mono)

        async def beat(ws: ClientConnection) -> None:
            while True:
                await asyncio.sleep(0.05)
                await ws.send(p.encode(p.Heartbeat(t_mono=time.monotonic())))

        async def publish() -> None:
            t0 = time.monotonic()
            for i in range(n):
                delay = t0 + i / rate - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                msg = p.EmgChunk.from_array(
                    chunk, source="bench", fs=2000.0, first_index=i * samples, t_first=0.0
                )
                msg.seq = i
                msg.t_mono = time.monotonic()
                await pub.send(p.encode(msg))

        async with asyncio.TaskGroup() as tg:
            beats = [tg.create_task(beat(sub))] if hello else []
            receiver = tg.create_task(receive())
            await publish()
            try:
                async with asyncio.timeout(10):
                    await receiver
            except TimeoutError:
                receiver.cancel()
            for b in beats:
                b.cancel()
    ms = np.asarray(lat) * 1e3
    return LatencyResult(
        name,
        n,
        len(lat),
        float(np.percentile(ms, 50)) if len(ms) else float("nan"),
        float(np.percentile(ms, 99)) if len(ms) else float("nan"),
        float(ms.max()) if len(ms) else float("nan"),
    )


def _run_server(target: Any) -> tuple[Any, int]:
    ctx = mp.get_context("spawn")
    q: MpQueue[Any] = ctx.Queue()
    proc = ctx.Process(target=target, args=(q,), daemon=True)
    proc.start()
    port = int(q.get(timeout=30))
    return proc, port


def bench_relay(n: int = 2000, rate: float = 500.0, samples: int = 50) -> list[LatencyResult]:
    """Measure the bare forwarder (baseline) and the relay; return both results.

    Args:
        n: frames per run.
        rate: frames per second sent.
        samples: samples per EMG chunk (11 channels).
    """
    results = []
    for name, target, hello in (
        ("bare websockets forwarder", _bare_process, False),
        ("myoreach relay", _relay_process, True),
    ):
        proc, port = _run_server(target)
        try:
            url = f"ws://127.0.0.1:{port}"
            results.append(asyncio.run(_measure(name, url, hello, n, rate, samples)))
        finally:
            proc.terminate()
            proc.join(5)
    return results
