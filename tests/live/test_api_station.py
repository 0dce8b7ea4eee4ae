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
from sqlalchemy import select

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.robot_service import SUBSCRIPTIONS, RobotService
from myoreach.live.session_runner import free_port
from myoreach.live.settings import LiveSettings
from myoreach.live.station_client import LiveStationClient, station_from_settings
from myoreach.services.passwords import Passwords
from myoreach.storage import (
    AuditEntry,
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


async def _host(peer: Peer) -> None:
    """The host's answer to every session start: the patient's models are ready."""
    while True:
        m = await peer.recv()
        if isinstance(m, p.SessionStart):
            peer.publish(p.HostStatus(session_id=m.session_id, state="ready",
                                      patient_id=m.patient_id, message="ready"))  # fmt: skip


async def _until(peer: Peer, pred, timeout: float = 10.0) -> p.Message:
    async with asyncio.timeout(timeout):
        while not pred(m := await peer.recv()):
            pass
    return m


@pytest.mark.slow
def test_api_start_pause_estop_reset_and_move_reach_the_robot(live_settings, tmp_path):
    """Through ``myoreach api`` as a process, the real robot and the real station recorder:
    a start runs the session, pause and resume hold and release the arm, an e-stop latches
    and ends the session (pass interrupted), a new session and a move are refused until the
    deliberate reset, which moves nothing; then a move brings the handle where asked."""
    from myoreach.live.recorder import StationRecorder
    from myoreach_sim.station import RobotStation

    from .scripted import recorder_peer

    db = f"sqlite:///{tmp_path / 'api.db'}"
    upgrade_database(db)
    engine = make_engine(db)
    factory = make_session_factory(engine)
    with factory.begin() as s:
        pw = Passwords(time_cost=1, memory_kib=1024, parallelism=1).hash(PASSWORD)
        s.add(User(username="dr.lee", password_hash=pw, role="clinician"))
    station = RobotStation()
    api_port = free_port()

    async def go() -> dict[str, Any]:
        out: dict[str, Any] = {}
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            proc = _api_process(tmp_path, db, relay.port, api_port)
            try:
                robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=2)
                host = Peer(relay.url, "host", TOKEN, subscribe=["session.event"], timeout_s=2)
                watch = Peer(relay.url, "dashboard", TOKEN,
                             subscribe=["session.event", "estop", "robot.state"],
                             timeout_s=2)  # fmt: skip
                rp = recorder_peer(relay)
                links = [tg.create_task(x.run()) for x in (robot, host, watch, rp)]
                for x in (robot, host, watch, rp):
                    await x.wait_connected()
                service = RobotService(robot, station)
                links += [tg.create_task(service.run()), tg.create_task(_host(host)),
                          tg.create_task(StationRecorder(rp, factory, station_id="t").run())]
                base = f"http://127.0.0.1:{api_port}"
                async with httpx.AsyncClient(base_url=base, timeout=20) as c:
                    await _wait_health(c, proc)
                    r = await c.post(
                        "/api/v1/auth/token", data={"username": "dr.lee", "password": PASSWORD}
                    )
                    assert r.status_code == 200, r.text
                    c.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
                    r = await c.post("/api/v1/patients", json={"code": "P001", "consent": {
                        "given_on": "2026-12-01"}})  # fmt: skip
                    assert r.status_code == 201, r.text
                    body = {"patient_id": r.json()["id"], "mode": "open-loop", "path": "circle",
                            "passes": 2}  # fmt: skip
                    r = await c.post("/api/v1/sessions", json=body)
                    assert r.status_code == 201 and r.json()["planned_passes"] == 2, r.text
                    sid = r.json()["id"]
                    r = await c.post(f"/api/v1/sessions/{sid}/start")
                    assert r.status_code == 200, r.text
                    out["status"] = r.json()["status"]
                    await _until(watch, lambda m: isinstance(m, p.RobotState) and m.trial == 0)
                    out["pause"] = (await c.post(f"/api/v1/sessions/{sid}/pause")).status_code
                    out["paused"] = await _until(
                        watch, lambda m: isinstance(m, p.RobotState) and m.paused
                    )
                    out["resume"] = (await c.post(f"/api/v1/sessions/{sid}/resume")).status_code
                    await _until(watch, lambda m: isinstance(m, p.RobotState) and not m.paused)
                    r = await c.post(f"/api/v1/sessions/{sid}/emergency-stop")
                    assert r.status_code == 200, r.text
                    out["estop_status"] = r.json()["status"]
                    out["latched"] = await _until(
                        watch, lambda m: isinstance(m, p.RobotState) and m.estopped
                    )
                    final = station.state()
                    # a new session does not clear the latched stop: its start is refused
                    r = await c.post("/api/v1/sessions", json=body)
                    sid2 = r.json()["id"]
                    out["refused"] = await c.post(f"/api/v1/sessions/{sid2}/start")
                    out["planned"] = (await c.get(f"/api/v1/sessions/{sid2}")).json()["status"]
                    out["move_latched"] = await c.post(
                        "/api/v1/station/move-to", json={"x": 0.1, "y": -0.5}
                    )
                    out["still_latched"] = station.estopped
                    # the deliberate reset clears it, without moving the arm
                    out["reset"] = await c.post("/api/v1/station/estop-reset")
                    out["after_reset"] = station.estopped
                    out["moved"] = np.hypot(
                        *np.subtract(station.state().position[:2], final.position[:2])
                    )
                    out["move"] = await c.post("/api/v1/station/move-to", json={"x": 0.1,
                                                                              "y": -0.5})
                    out["move_bad"] = await c.post(
                        "/api/v1/station/move-to", content=b'{"x": NaN, "y": 0.0}',
                        headers={"Content-Type": "application/json"},
                    )  # fmt: skip
                    await _until(watch, lambda m: isinstance(m, p.RobotState)
                                 and not m.moving_to_start and abs(m.x - 0.1) < 2e-3)
                    r = await c.post(f"/api/v1/sessions/{sid2}/start")
                    assert r.status_code == 200, r.text
                for t in links:
                    t.cancel()
            finally:
                proc.terminate()
                proc.wait(10)
            return {**out, "sid": sid}

    out = asyncio.run(go())
    assert out["status"] == "running"
    assert out["pause"] == 200 and out["paused"].paused and out["resume"] == 200
    assert out["estop_status"] == "emergency_stopped" and out["latched"].estopped
    assert out["refused"].status_code == 503
    assert "latched" in out["refused"].json()["error"]["message"]
    assert out["planned"] == "planned" and out["still_latched"]
    assert out["move_latched"].status_code == 503
    assert "latched" in out["move_latched"].json()["error"]["message"]
    assert out["reset"].status_code == 200 and out["reset"].json() == {"robot_confirmed": True}
    assert not out["after_reset"] and out["moved"] < 1e-3
    assert out["move"].status_code == 202 and out["move_bad"].status_code == 422
    with factory() as s:
        row = s.get(TrainingSession, out["sid"])
        assert row is not None and row.status == "emergency_stopped"
        assert [t.status for t in row.trials] == ["interrupted"]
        actions = {a for (a,) in s.execute(select(AuditEntry.action))}
    engine.dispose()
    assert {"session_start", "session_pause", "session_resume", "session_emergency_stop",
            "estop_reset", "move_to", "move_to_failed"} <= actions  # fmt: skip
