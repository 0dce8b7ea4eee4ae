"""``myoreach session``: one complete session through the real processes and sockets."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys

import msgspec
import psutil
import pytest
from sqlalchemy import create_engine, select
from websockets.asyncio.client import connect

from myoreach import protocol as p
from myoreach.live.session_runner import SessionRequest, free_port, run_session
from myoreach.storage import TrainingSession

#: The station's defaults (heartbeat timeout 2 s) are set for a loaded machine already.
LENIENT: dict[str, str] = {}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    """Shared by the tests of this module: the virtual patient's grid and model are cached."""
    return tmp_path_factory.mktemp("station")


@pytest.mark.slow
def test_session_json_contract(data_dir):
    db = f"sqlite:///{data_dir / 'myoreach.db'}"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "myoreach.live",
            "session",
            "--virtual-patient",
            "--mode",
            "open-loop",
            "--path",
            "circle",
            "--duration",
            "3",
            "--db",
            db,
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=400,
        env={**os.environ, "MYOREACH_DATA_DIR": str(data_dir), **LENIENT},
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    print(json.dumps(report, indent=1))
    assert report["status"] == "completed" and report["pass_status"] == "completed"
    # nothing lost on the way to the database: the stored EMG spans exactly its samples
    assert report["emg_samples_recorded"] == report["emg_samples_spanned"] >= 6000
    assert report["data_gaps"] == 0 and report["recorder"]["emg_gaps"] == 0
    assert report["host"]["gaps"] == 0
    # the host's intents of the session are stored; those that cross its start or end may
    # differ: at most the intent deadline (200 ms at 40 per second) at each end, the time the
    # start and end may take to reach the host and the recorder on a loaded machine
    assert abs(report["intents_recorded"] - report["intents_sent"]) <= 2 * 0.2 * 40
    # the robot applies intents during the pass only (3 s of the host's 40 per second);
    # intents older than the 200 ms deadline are (rightly) not applied on a loaded machine
    assert 0.5 * 3 * 40 <= report["intents_applied"] <= report["intents_sent"]
    assert report["frames_rejected"] == 0 and report["journal_lost"] == 0
    assert report["peer_link_losses"] == 0
    lat = report["latency_ms"]
    assert 0 < lat["p50"] <= lat["p99"]
    m = report["metrics"]
    for key in ("smoothness", "range_deviation", "normalized_path_length"):
        assert key in m
    assert 0 < m["range_deviation"] <= 1 and m["trajectory_length"] > 0.01  # the arm moved
    assert m["duration"] == pytest.approx(3.0, abs=0.1)
    engine = create_engine(db)
    with engine.connect() as c:
        status = c.scalar(
            select(TrainingSession.status).where(TrainingSession.id == report["session_id"])
        )
    engine.dispose()
    assert status == "completed"


async def rogue(url: str, token: str) -> list[str]:
    """Bad frames while the session runs: a wrong token, then garbage, oversized, version."""
    codes = []
    async with connect(url) as ws:
        await ws.send(p.encode(p.Hello(role="host", token="guessed")))
        codes.append(p.decode(await ws.recv()).code)
    async with connect(url, max_size=None) as ws:
        await ws.send(p.encode(p.Hello(role="dashboard", token=token)))
        assert isinstance(p.decode(await ws.recv()), p.Welcome)
        bad = (
            b"\xc1\xc1",
            b"\x00" * (2 << 20),
            msgspec.msgpack.encode({"type": "heartbeat", "v": 7}),
        )
        for frame in bad:
            await ws.send(frame)
        while len(codes) < 4:
            m = p.decode(await ws.recv())
            if isinstance(m, p.ErrorReply):
                codes.append(m.code)
    return codes


@pytest.mark.slow
def test_bad_frames_and_crashed_host_during_a_session(data_dir):
    """Bad frames are refused while the session runs; then SIGKILL the host mid-trial: the
    session ends interrupted and everything recorded before stays."""
    db = f"sqlite:///{data_dir / 'crash.db'}"
    port = free_port()
    req = SessionRequest(
        mode="open-loop",
        path="circle",
        duration=4.0,
        database_url=db,
        data_dir=data_dir,
        relay_port=port,
        token="t0ken-for-test",
    )
    codes: list[str] = []
    started = asyncio.Event()

    def say(msg: str) -> None:
        if msg.startswith("pass:"):
            started.set()

    async def killer() -> None:
        await started.wait()
        codes.extend(await rogue(f"ws://127.0.0.1:{port}", "t0ken-for-test"))
        await asyncio.sleep(1.0)
        me = psutil.Process()
        for child in me.children(recursive=True):
            if "host-process" in child.cmdline():
                os.kill(child.pid, signal.SIGKILL)
                return
        raise AssertionError("host process not found")

    async def go():
        async with asyncio.TaskGroup() as tg:
            tg.create_task(killer())
            return await run_session(req, say)

    os.environ.update(LENIENT)
    try:
        report = asyncio.run(go())
    finally:
        for k in LENIENT:
            os.environ.pop(k, None)
    assert codes == ["unauthenticated", "malformed", "oversized", "version"]
    assert report["frames_rejected"] == 4
    assert report["status"] == "interrupted"
    assert "host" in report["lost_processes"] and "host" in report["end_reason"]
    assert report["intents_recorded"] > 0
    # what was streamed until the session ended is all there
    assert report["emg_samples_recorded"] == report["emg_samples_spanned"] > 0
    assert report["data_gaps"] == 0
    engine = create_engine(db)
    with engine.connect() as c:
        status = c.scalar(
            select(TrainingSession.status).where(TrainingSession.id == report["session_id"])
        )
    engine.dispose()
    assert status == "interrupted"
