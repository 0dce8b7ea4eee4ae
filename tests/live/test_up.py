"""``myoreach up``: the whole station as real processes, driven through the REST API."""

from __future__ import annotations

import asyncio
import contextlib
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import psutil
import pytest
from sqlalchemy import func, select

from myoreach.live.credentials import credential_roles
from myoreach.live.peer import Peer
from myoreach.live.session_runner import free_port
from myoreach.storage import (
    EmgChunk,
    RobotSample,
    TrainingSession,
    Trial,
    make_engine,
    make_session_factory,
)

from .up_output import log_in, read_lines, until, wait_line

PASSWORD = "a-long-password"
TOKEN = "up-test-token"
#: Cheap password hashing on a loaded 2-core CI machine.
ENV = {
    "MYOREACH_ARGON2_TIME_COST": "1",
    "MYOREACH_ARGON2_MEMORY_KIB": "1024",
    "MYOREACH_ARGON2_PARALLELISM": "1",
}


def _count(factory, table, sid: int) -> int:  # type: ignore[no-untyped-def]
    with factory() as db:
        return int(
            db.scalar(select(func.count()).select_from(table).where(table.session_id == sid))
        )


async def _peers(url: str) -> set[str]:
    """Roles connected to the relay at ``url`` (from its presence roster)."""
    peer = Peer(url, "api", TOKEN, subscribe=["presence"], timeout_s=2.0)
    task = asyncio.ensure_future(peer.run())
    try:
        await peer.wait_connected(10)
        wanted = ("robot", "host", "sensor", "recorder", "dashboard")
        async with asyncio.timeout(10):
            while not all(peer.alive(r) for r in wanted):
                await asyncio.sleep(0.05)
        return {s.role for s in peer.presence.values() if s.alive}
    except TimeoutError:
        return {s.role for s in peer.presence.values() if s.alive}
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_up_runs_a_session_through_the_api(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 'myoreach.db'}"
    api_port, dash_port = free_port(), free_port()
    env = {
        **os.environ,
        **ENV,
        "MYOREACH_DATA_DIR": str(tmp_path),
        "MYOREACH_DATABASE_URL": db,
        "MYOREACH_RELAY_PORT": str(free_port()),
        "MYOREACH_PATIENT_SCREEN_PORT": str(free_port()),
        "MYOREACH_STATION_TOKEN": TOKEN,
    }
    script = str(Path(sys.executable).parent / "myoreach")
    t0 = time.monotonic()
    up = subprocess.Popen(
        [script, "up", "--api-port", str(api_port), "--dashboard-port", str(dash_port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        # as a background job of a non-interactive shell (and CI) starts it: SIGINT ignored;
        # up must still stop cleanly on SIGINT
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=read_lines, args=(up.stderr, lines), daemon=True).start()
    seen: list[str] = []
    children: list[psutil.Process] = []
    try:
        line = wait_line(lines, "Clinician dashboard:", 300, seen)
        startup_s = time.monotonic() - t0
        print(f"myoreach up ready in {startup_s:.1f} s")
        assert f"http://127.0.0.1:{dash_port}" in line
        wait_line(lines, "Ctrl-C stops everything", 10, seen)
        # first start: an admin account whose password is kept 0600, and not printed where
        # the output is not a terminal (a service's log), only the file's place
        admin_file = tmp_path / "initial_admin_password"
        admin_password = admin_file.read_text().strip()
        assert oct(admin_file.stat().st_mode & 0o777) == "0o600"
        assert not any(admin_password in x for x in seen), seen
        assert any(f"its password is in {admin_file}" in x for x in seen), seen
        # the data directory and what the station wrote in it are the owner's only
        assert oct(tmp_path.stat().st_mode & 0o777) == "0o700"
        loose = [f for f in tmp_path.rglob("*") if f.is_file() and f.stat().st_mode & 0o077]
        assert not loose, loose
        children = psutil.Process(up.pid).children(recursive=True)
        assert len(children) >= 7  # relay, robot, host, sensor, recorder, api, dashboard

        roles = asyncio.run(_peers(f"ws://127.0.0.1:{env['MYOREACH_RELAY_PORT']}"))
        # every station process is on the relay, the dashboard too (relay mode)
        assert {"robot", "host", "sensor", "recorder", "dashboard"} <= roles, roles
        # each holds its own credential; the station secret is the relay's alone
        held = {}
        for c in children:
            cmd = " ".join(c.cmdline())
            if "myoreach" in cmd:
                held[cmd.split("myoreach")[-1]] = c.environ().get("MYOREACH_STATION_TOKEN", "")
        secret_holders = [cmd for cmd, tok in held.items() if tok == TOKEN]
        assert secret_holders == [".live relay"], held
        robot = next(tok for cmd, tok in held.items() if "robot-process" in cmd)
        assert credential_roles(TOKEN, robot) == {"robot"}
        dash = next(tok for cmd, tok in held.items() if "dashboard serve" in cmd)
        assert credential_roles(TOKEN, dash) == {"dashboard", "recorder"}
        with socket.create_connection(("127.0.0.1", dash_port), timeout=5):
            pass  # the dashboard answers
        r = httpx.get(f"http://127.0.0.1:{dash_port}/", timeout=10)
        assert r.status_code == 200
        api = httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=20)
        assert api.get("/api/v1/health").status_code == 200
        r = api.post("/api/v1/auth/token", data={"username": "admin", "password": admin_password})
        assert r.status_code == 200, r.text
        assert "admin" in r.json()["scope"].split()
        admin_auth = {"Authorization": f"Bearer {r.json()['access_token']}"}

        made = subprocess.run(
            [script, "user", "create", "--username", "dr.lee", "--role", "clinician",
             "--password-stdin"],
            input=PASSWORD + "\n", text=True, capture_output=True, env=env, timeout=60,
        )  # fmt: skip
        assert made.returncode == 0, made.stderr
        # the admin puts the new clinician on the virtual patient's care team
        everyone = api.get("/api/v1/patients", headers=admin_auth).json()["items"]
        (vp,) = [x for x in everyone if x["code"] == "VIRTUAL-1"]
        users = api.get("/api/v1/users", headers=admin_auth).json()
        (lee,) = [u for u in users if u["username"] == "dr.lee"]
        r = api.put(f"/api/v1/patients/{vp['id']}/clinicians/{lee['id']}", headers=admin_auth)
        assert r.status_code == 204, r.text
        log_in(api, "dr.lee", PASSWORD)
        # the virtual patient has its trained models (a patient without any: the station
        # ends the session at once, "the classifier cannot run")
        r = api.get("/api/v1/patients")
        assert r.status_code == 200, r.text
        assert [x["id"] for x in r.json()["items"] if x["code"] == "VIRTUAL-1"] == [vp["id"]]
        body = {"patient_id": vp["id"], "mode": "open-loop", "path": "circle"}
        sid = api.post("/api/v1/sessions", json=body).json()["id"]
        r = api.post(f"/api/v1/sessions/{sid}/start")
        assert r.status_code == 200, r.text
        assert r.json()["status"] == "running"

        engine = make_engine(db)
        factory = make_session_factory(engine)
        try:

            def both() -> bool:
                return (
                    _count(factory, RobotSample, sid) > 30 and _count(factory, EmgChunk, sid) > 30
                )

            recorded = until(both, 20)
            assert recorded, (_count(factory, RobotSample, sid), _count(factory, EmgChunk, sid))

            r = api.post(f"/api/v1/sessions/{sid}/emergency-stop")
            assert r.status_code == 200, r.text
            assert r.json()["status"] == "emergency_stopped"

            def estop_recorded() -> bool:
                with factory() as s:
                    q = select(func.count()).where(
                        RobotSample.session_id == sid, RobotSample.safety_state == "estop"
                    )
                    return bool(s.scalar(q))

            assert until(estop_recorded, 10)  # the robot latched it and says so
            assert until(lambda: _count(factory, Trial, sid) == 1, 10)
            # the station closed the session: no more rows (60 Hz robot states would keep coming)
            counts = [_count(factory, RobotSample, sid)]
            while len(counts) < 20 and (len(counts) < 2 or counts[-1] != counts[-2]):
                time.sleep(0.5)
                counts.append(_count(factory, RobotSample, sid))
            time.sleep(1.0)
            assert counts[-1] == counts[-2] == _count(factory, RobotSample, sid), counts
            with factory() as s:
                trial = s.scalars(select(Trial).where(Trial.session_id == sid)).one()
                row = s.get(TrainingSession, sid)
                assert trial.status == "interrupted"
                assert row is not None and row.status == "emergency_stopped"
        finally:
            engine.dispose()
        api.close()

        up.send_signal(signal.SIGINT)
        code = up.wait(60)
        assert code == 0, "\n".join(seen)
        _, alive = psutil.wait_procs(children, timeout=10)
        assert not alive, [c.pid for c in alive]
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(10)
        for c in children:
            if c.is_running():
                c.kill()
