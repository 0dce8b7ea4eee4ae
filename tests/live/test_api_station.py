"""``myoreach api`` forwards session commands to the live station (real sockets, real robot);
a latched emergency stop refuses a new session until the station's reset endpoint clears it."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from myoreach.api.security import Passwords
from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.robot_service import SUBSCRIPTIONS, RobotService
from myoreach.live.session_runner import free_port
from myoreach.live.settings import LiveSettings
from myoreach.live.station_client import LiveStationClient, station_from_settings
from myoreach.storage import (
    TrainingSession,
    User,
    make_engine,
    make_session_factory,
    upgrade_database,
)

from .conftest import TOKEN

PASSWORD = "a-long-password"


def test_station_from_settings(live_settings):
    client = station_from_settings(live_settings)
    assert isinstance(client, LiveStationClient)
    assert client.url == live_settings.relay_url
    assert station_from_settings(LiveSettings(station_token="")) is None


def _api_process(tmp: Path, db: str, relay_port: int, api_port: int) -> subprocess.Popen[bytes]:
    env = {
        **os.environ,
        "MYOREACH_DATA_DIR": str(tmp),
        "MYOREACH_DATABASE_URL": db,
        "MYOREACH_RELAY_PORT": str(relay_port),
        "MYOREACH_STATION_TOKEN": TOKEN,
        "MYOREACH_JWT_SECRET": "s" * 48,
        "MYOREACH_API_PORT": str(api_port),
    }
    script = Path(sys.executable).parent / "myoreach"
    return subprocess.Popen(
        [str(script), "api"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


async def _wait_health(client: httpx.AsyncClient, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        try:
            if (await client.get("/api/v1/health")).status_code == 200:
                return
        except httpx.TransportError:
            pass
        await asyncio.sleep(0.1)
    raise AssertionError("API did not answer")


@pytest.mark.slow
def test_api_start_and_estop_reach_the_robot(live_settings, tmp_path):
    from myoreach_sim.station import RobotStation

    db = f"sqlite:///{tmp_path / 'api.db'}"
    upgrade_database(db)
    engine = make_engine(db)
    with make_session_factory(engine).begin() as s:
        pw = Passwords(time_cost=1, memory_kib=1024, parallelism=1).hash(PASSWORD)
        s.add(User(username="dr.lee", password_hash=pw, role="clinician"))
    engine.dispose()
    station = RobotStation()
    api_port = free_port()

    async def go() -> tuple[list[str], int, p.RobotState, bool, str, tuple[Any, ...]]:
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            proc = _api_process(tmp_path, db, relay.port, api_port)
            try:
                robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6)
                watch = Peer(
                    relay.url, "dashboard", TOKEN, subscribe=["session.event", "estop"],
                    timeout_s=0.6,
                )  # fmt: skip
                links = [tg.create_task(x.run()) for x in (robot, watch)]
                for x in (robot, watch):
                    await x.wait_connected()
                service = RobotService(robot, station)
                serving = tg.create_task(service.run())
                base = f"http://127.0.0.1:{api_port}"
                async with httpx.AsyncClient(base_url=base, timeout=20) as c:
                    await _wait_health(c, proc)
                    r = await c.post(
                        "/api/v1/auth/token", data={"username": "dr.lee", "password": PASSWORD}
                    )
                    assert r.status_code == 200, r.text
                    c.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
                    r = await c.post("/api/v1/patients", json={"code": "P001"})
                    assert r.status_code == 201, r.text
                    body = {"patient_id": r.json()["id"], "mode": "open-loop", "path": "circle"}
                    r = await c.post("/api/v1/sessions", json=body)
                    assert r.status_code == 201, r.text
                    sid = r.json()["id"]
                    r = await c.post(f"/api/v1/sessions/{sid}/start")
                    assert r.status_code == 200, r.text
                    status = r.json()["status"]
                    kinds: list[str] = []
                    async with asyncio.timeout(5):
                        while len(kinds) < 2:
                            m = await watch.recv()
                            if isinstance(m, p.SessionEvent) and m.session_id == sid:
                                kinds.append(m.kind)
                    assert not station.estopped and len(kinds) == 2
                    r = await c.post(f"/api/v1/sessions/{sid}/emergency-stop")
                    assert r.status_code == 200, r.text
                    async with asyncio.timeout(5):
                        while not isinstance(m := await watch.recv(), p.Estop):
                            pass
                        while len(kinds) < 4:
                            m = await watch.recv()
                            if isinstance(m, p.SessionEvent) and m.session_id == sid:
                                kinds.append(f"{m.kind}:{m.detail}")
                    async with asyncio.timeout(5):
                        while not station.estopped:
                            await asyncio.sleep(0.01)
                    service.publish_state()
                    latched = station.estopped
                    final = station.state()
                    # a new session does not clear the latched stop: its start is refused
                    r = await c.post("/api/v1/sessions", json=body)
                    sid2 = r.json()["id"]
                    refused = await c.post(f"/api/v1/sessions/{sid2}/start")
                    planned = (await c.get(f"/api/v1/sessions/{sid2}")).json()["status"]
                    still_latched = station.estopped
                    # the deliberate reset clears it, without moving the arm; then it starts
                    reset = await c.post("/api/v1/station/estop-reset")
                    after_reset = station.estopped
                    moved = np.hypot(*np.subtract(station.state().position[:2], final.position[:2]))
                    r = await c.post(f"/api/v1/sessions/{sid2}/start")
                    assert r.status_code == 200, r.text
                for t in [*links, serving]:
                    t.cancel()
            finally:
                proc.terminate()
                proc.wait(10)
            state = p.RobotState(x=final.position[0], y=final.position[1], estopped=final.estop)
            second = (refused, planned, still_latched, reset, after_reset, moved)
            return kinds, sid, state, latched, status, second

    kinds, sid, state, latched, status, second = asyncio.run(go())
    # the e-stop also ends the trial (interrupted) and the session at the station
    assert kinds == [
        "session_start",
        "trial_start",
        "trial_end:interrupted",
        "session_end:emergency_stop",
    ]
    assert status == "running"
    assert latched and state.estopped
    refused, planned, still_latched, reset, after_reset, moved = second
    assert refused.status_code == 503 and "latched" in refused.json()["error"]["message"]
    assert planned == "planned" and still_latched
    assert reset.status_code == 200 and reset.json() == {"robot_confirmed": True}
    assert not after_reset and moved < 1e-3
    engine = make_engine(db)
    with make_session_factory(engine)() as s:
        row = s.get(TrainingSession, sid)
        assert row is not None and row.status == "emergency_stopped"
    engine.dispose()
