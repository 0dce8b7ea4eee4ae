"""Host intent service over real sockets: replay → relay → host → intents, direct and via LSL."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import numpy as np
import pytest

from myoreach import protocol as p
from myoreach.live.host_pipeline import IntentPipeline
from myoreach.live.host_service import STAGES, HostService
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.replay_source import ReplaySource
from myoreach.live.sensor import stream_source
from myoreach.recording import save_recording

from .conftest import TOKEN
from .synthetic import cue_recording, trained_model


async def intents_through_relay(settings, make_source, n_expected: int):
    """Run sensor → relay → host → collector; return the intents the collector saw."""
    async with Relay(settings).running() as relay, asyncio.TaskGroup() as tg:
        sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=0.6)
        host = Peer(relay.url, "host", TOKEN, subscribe=["emg", "robot.state"], timeout_s=0.6)
        rec = Peer(relay.url, "recorder", TOKEN, subscribe=["intent"], timeout_s=0.6)
        links = [tg.create_task(x.run()) for x in (sensor, host, rec)]
        for x in (sensor, host, rec):
            await x.wait_connected()
        service = HostService(host, IntentPipeline({"*": trained_model()}))
        serving = tg.create_task(service.run())
        source = await asyncio.to_thread(make_source)
        await stream_source(source, sensor, chunk_samples=50, realtime=False)
        got: list[p.Intent] = []
        async with asyncio.timeout(30):
            while len(got) < n_expected:
                m = await rec.recv()
                if isinstance(m, p.Intent):
                    got.append(m)
        for t in [*links, serving]:
            t.cancel()
        return got, service.counters


@pytest.mark.slow
def test_relay_and_lsl_give_the_direct_intents(live_settings, tmp_path):
    rec = cue_recording(12, seed=7)
    direct = []
    pipe = IntentPipeline({"*": trained_model()})
    for start in range(0, rec.n_samples, 200):
        direct.extend(pipe.process(rec.emg[start : start + 200], 0.0))
    expected = [(d.cls, d.window_end_index) for d in direct]
    n = len(expected)

    via_relay, counters = asyncio.run(
        intents_through_relay(live_settings, lambda: ReplaySource(rec), n)
    )
    assert [(m.cls, m.window_end_index) for m in via_relay] == expected
    assert counters.gaps == 0 and counters.chunks_refused == 0
    assert counters.samples == rec.n_samples
    for m in via_relay:
        assert list(m.stamps) == list(STAGES)
        times = [m.stamps[s] for s in STAGES]
        assert times == sorted(times)
        assert m.t_mono >= m.stamps["published"]
    np.testing.assert_allclose(
        [m.probabilities for m in via_relay], [d.probabilities for d in direct], atol=1e-9
    )

    from myoreach.live.lsl import LslSource, use_local_lsl

    path = tmp_path / "rec.npz"
    save_recording(path, rec)
    cfg = use_local_lsl(tmp_path / "lsl_api.cfg")
    stream = "host-test"
    proc = subprocess.Popen(
        [sys.executable, "-m", "myoreach.live", "replay", "--lsl", str(path), "--name", stream],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={
            "MYOREACH_LSL_CONFIG": str(cfg),
            "MYOREACH_DATA_DIR": str(tmp_path),
            "HOME": str(tmp_path),
        },
    )
    try:
        via_lsl, lsl_counters = asyncio.run(
            intents_through_relay(live_settings, lambda: LslSource(stream, resolve_timeout=20.0), n)
        )
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0
    assert [(m.cls, m.window_end_index) for m in via_lsl] == expected
    assert lsl_counters.gaps == 0


def test_host_refuses_bad_chunks_and_keeps_going(live_settings):
    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=0.6)
            host = Peer(relay.url, "host", TOKEN, subscribe=["emg"], timeout_s=0.6)
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=["intent"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (sensor, host, rec)]
            for x in (sensor, host, rec):
                await x.wait_connected()
            service = HostService(host, IntentPipeline({"*": trained_model()}))
            serving = tg.create_task(service.run())
            bad_nan = np.zeros((50, 11), np.float32)
            bad_nan[3, 4] = np.nan
            sensor.publish(
                p.EmgChunk.from_array(bad_nan, source="t", fs=2000.0, first_index=0, t_first=0.0)
            )
            sensor.publish(
                p.EmgChunk.from_array(
                    np.zeros((50, 8)), source="t", fs=2000.0, first_index=0, t_first=0.0
                )
            )
            sensor.publish(
                p.EmgChunk.from_array(
                    np.zeros((50, 11)), source="t", fs=1000.0, first_index=0, t_first=0.0
                )
            )
            good = cue_recording(1, seed=2).emg[:500]
            sensor.publish(
                p.EmgChunk.from_array(good, source="t", fs=2000.0, first_index=0, t_first=0.0)
            )
            m = await asyncio.wait_for(rec.recv(), 10)
            for t in [*links, serving]:
                t.cancel()
            return service.counters, m

    counters, first = asyncio.run(go())
    assert counters.chunks_refused == 3
    reasons = " | ".join(counters.refused_reasons)
    assert "NaN" in reasons and "8 channels" in reasons and "1000.0 Hz" in reasons
    assert isinstance(first, p.Intent) and first.window_end_index == 449
    assert counters.chunks == 1
