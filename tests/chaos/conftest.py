"""One ``myoreach up`` for the chaos tests, as a clinic runs it, and the means to break it.

The station runs as its real processes under its real supervisor on a fresh SQLite file;
the tests start sessions through the REST API (the virtual patient, who has a trained
model), watch the robot through a relay peer of their own (role ``api``: its coming and
going means nothing to the station), read the supervisor's health file for pids and
restarts, and kill or freeze children with signals.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import psutil
import pytest

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.session_runner import free_port
from myoreach.live.station_health import read_health
from myoreach.storage import make_engine, make_session_factory

TOKEN = "chaos-station-token"
PASSWORD = "a-long-clinician-password"
ENV = {
    "MYOREACH_ARGON2_TIME_COST": "1",
    "MYOREACH_ARGON2_MEMORY_KIB": "1024",
    "MYOREACH_ARGON2_PARALLELISM": "1",
}


def until(cond: Callable[[], Any], timeout: float, what: str, poll: float = 0.05) -> Any:
    """Poll ``cond`` until it returns a true value (returned); fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        assert time.monotonic() < deadline, f"not within {timeout} s: {what}"
        time.sleep(poll)


class Watcher:
    """A relay peer (role ``api``) in a thread: keeps the robot's states (with the time each
    arrived) and the session service's messages; reconnects by itself."""

    def __init__(self, url: str) -> None:
        self.states: deque[tuple[float, p.RobotState]] = deque(maxlen=20_000)
        self.session: dict[int, p.SessionState] = {}
        self.ends: dict[int, p.SessionEnd] = {}
        self._peer = Peer(url, "api", TOKEN, name="chaos-watcher",
                          subscribe=["robot.state", "session.event"], timeout_s=5.0)  # fmt: skip
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        async def main() -> None:
            async def read() -> None:
                while True:
                    m = await self._peer.recv()
                    if isinstance(m, p.RobotState):
                        self.states.append((time.monotonic(), m))
                    elif isinstance(m, p.SessionState):
                        self.session[m.session_id] = m
                    elif isinstance(m, p.SessionEnd):
                        self.ends[m.session_id] = m

            self._main = asyncio.gather(self._peer.run(), read())
            await self._main

        with contextlib.suppress(BaseException):
            self._loop.run_until_complete(main())

    def latest(self) -> p.RobotState | None:
        return self.states[-1][1] if self.states else None

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._main.cancel)
        self._thread.join(5)


@dataclass
class UpStation:
    """The running station and its helpers."""

    proc: subprocess.Popen[bytes]
    data_dir: Path
    db_url: str
    api: httpx.Client
    dashboard_url: str
    patient_screen_url: str
    relay_url: str
    patient_id: int
    watcher: Watcher
    lines: list[str] = field(default_factory=list)

    def health(self) -> Any:
        return read_health(self.data_dir)

    def pid(self, child: str) -> int:
        pid = self.health().children[child].pid
        assert pid > 0, f"{child} is not running"
        return pid

    def restarts(self, child: str) -> int:
        return self.health().children[child].restarts

    def wait_ok(self, timeout: float = 90.0) -> None:
        """Every child runs, every station process is on the relay, the robot reports."""

        def ok() -> bool:
            h = self.health()
            if h.state != "ok" or any(c.state != "running" for c in h.children.values()):
                return False
            latest = self.watcher.states[-1][0] if self.watcher.states else 0.0
            return time.monotonic() - latest < 0.5

        until(ok, timeout, f"the station is not ok again: {self.health()}")

    def factory(self):  # type: ignore[no-untyped-def]
        return make_session_factory(make_engine(self.db_url))

    def start(self, passes: int = 3, mode: str = "closed-loop", path: str = "circle") -> int:
        body = {"patient_id": self.patient_id, "mode": mode, "path": path, "passes": passes}
        r = self.api.post("/api/v1/sessions", json=body)
        assert r.status_code == 201, r.text
        sid = int(r.json()["id"])
        r = self.api.post(f"/api/v1/sessions/{sid}/start")
        assert r.status_code == 200, r.text
        return sid

    def wait_running(self, sid: int, progress: float = 0.05, timeout: float = 60.0) -> None:
        def running() -> bool:
            s = self.watcher.session.get(sid)
            return bool(s and s.trial_status == "running" and s.progress >= progress)

        until(running, timeout, f"session {sid}'s pass does not run")

    def session_row(self, sid: int) -> dict[str, Any]:
        r = self.api.get(f"/api/v1/sessions/{sid}")
        assert r.status_code == 200, r.text
        return r.json()

    def trials(self, sid: int) -> list[dict[str, Any]]:
        r = self.api.get(f"/api/v1/sessions/{sid}/trials")
        assert r.status_code == 200, r.text
        return r.json()

    def wait_ended(self, sid: int, timeout: float = 30.0) -> dict[str, Any]:
        return until(
            lambda: (row := self.session_row(sid))["status"] not in ("planned", "running")
            and row,
            timeout, f"session {sid} did not end",
        )  # fmt: skip

    def rest_after(self, t0: float) -> float | None:
        """Seconds from ``t0`` (monotonic) to the first robot state at rest after it, by the
        time the state refers to (``t_state``, the robot's CLOCK_MONOTONIC): when the arm was
        at rest, not when this test's watcher thread got to read it."""
        for _, m in list(self.watcher.states):
            if m.t_state > t0 and math.hypot(m.vx, m.vy) < 1e-3:
                return m.t_state - t0
        return None

    def stop_after(self, t0: float) -> p.RobotState | None:
        """The first robot state after ``t0`` (monotonic, by ``t_state``) in which the robot
        stops the arm on its own: it holds it (a station peer was lost) or the intents went
        stale."""
        for _, m in list(self.watcher.states):
            if m.t_state > t0 and (m.held or "stale_intent" in m.limits):
                return m
        return None

    def moving(self) -> bool:
        m = self.watcher.latest()
        return m is not None and math.hypot(m.vx, m.vy) > 5e-3

    def a_session_works(self) -> int:
        """A new session starts, its pass runs and moves the arm, and a Stop stores it."""
        sid = self.start(passes=2, mode="open-loop")
        self.wait_running(sid, progress=0.1)
        assert until(self.moving, 20, "the arm does not move in the new session")
        r = self.api.post(f"/api/v1/sessions/{sid}/stop")
        assert r.status_code == 200, r.text
        row = self.wait_ended(sid)
        assert row["status"] == "stopped", row
        (trial,) = self.trials(sid)
        assert trial["status"] == "stopped" and trial["metrics"] is not None, trial
        return sid


def _log_in(api: httpx.Client, username: str, password: str) -> None:
    r = api.post("/api/v1/auth/token", data={"username": username, "password": password})
    assert r.status_code == 200, r.text
    api.headers["Authorization"] = f"Bearer {r.json()['access_token']}"


@pytest.fixture(scope="session")
def station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[UpStation]:
    data = tmp_path_factory.mktemp("chaos_station")
    db = f"sqlite:///{data / 'myoreach.db'}"
    api_port, dash_port, screen_port, relay_port = (free_port() for _ in range(4))
    env = {
        **os.environ, **ENV,
        "MYOREACH_DATA_DIR": str(data),
        "MYOREACH_DATABASE_URL": db,
        "MYOREACH_RELAY_PORT": str(relay_port),
        "MYOREACH_PATIENT_SCREEN_PORT": str(screen_port),
        "MYOREACH_STATION_TOKEN": TOKEN,
    }  # fmt: skip
    script = str(Path(sys.executable).parent / "myoreach")
    proc = subprocess.Popen(
        [script, "up", "--api-port", str(api_port), "--dashboard-port", str(dash_port)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        for raw in iter(proc.stderr.readline, b""):
            lines.put(raw.decode(errors="replace").rstrip())

    threading.Thread(target=read, daemon=True).start()
    up: UpStation | None = None
    children: list[psutil.Process] = []
    try:  # also when the start-up fails: never leave a station behind
        deadline = time.monotonic() + 400
        while not any("Ctrl-C stops everything" in x for x in seen):
            assert proc.poll() is None, "\n".join(seen)
            assert time.monotonic() < deadline, "\n".join(seen)
            with contextlib.suppress(queue.Empty):
                seen.append(lines.get(timeout=0.5))
        children = psutil.Process(proc.pid).children(recursive=True)
        made = subprocess.run(
            [script, "user", "create", "--username", "dr.chaos", "--role", "clinician",
             "--password-stdin"],
            input=PASSWORD + "\n", text=True, capture_output=True, env=env, timeout=60,
        )  # fmt: skip
        assert made.returncode == 0, made.stderr
        # the station's admin puts the clinician on the virtual patient's care team
        with httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=30) as admin:
            _log_in(admin, "admin", (data / "initial_admin_password").read_text().strip())
            everyone = admin.get("/api/v1/patients").json()["items"]
            (vp,) = [x for x in everyone if x["code"] == "VIRTUAL-1"]
            (me,) = [u for u in admin.get("/api/v1/users").json() if u["username"] == "dr.chaos"]
            r = admin.put(f"/api/v1/patients/{vp['id']}/clinicians/{me['id']}")
            assert r.status_code == 204, r.text
        api = httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=30)
        _log_in(api, "dr.chaos", PASSWORD)
        patients = api.get("/api/v1/patients").json()["items"]
        assert [x["id"] for x in patients if x["code"] == "VIRTUAL-1"] == [vp["id"]]
        watcher = Watcher(f"ws://127.0.0.1:{relay_port}")
        up = UpStation(proc, data, db, api, f"http://127.0.0.1:{dash_port}/",
                       f"http://127.0.0.1:{screen_port}/", f"ws://127.0.0.1:{relay_port}",
                       vp["id"], watcher, seen)  # fmt: skip

        def drain() -> None:  # keep the supervisor's lines for failure messages
            while True:
                seen.append(lines.get())

        threading.Thread(target=drain, daemon=True).start()
        up.wait_ok(120)
        yield up
    finally:
        if up is not None:
            up.watcher.close()
            up.api.close()
        if not children and proc.poll() is None:
            children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(90)
        except subprocess.TimeoutExpired:
            proc.kill()
        for c in children:
            if c.is_running():
                c.kill()


@pytest.fixture
def fresh_login(station: UpStation) -> UpStation:
    """The clinician's token is short-lived (15 min): log in again for each test."""
    _log_in(station.api, "dr.chaos", PASSWORD)
    station.wait_ok()
    return station


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    """The one ``myoreach up`` serves the tests that use it; they run last, so the station
    is stopped before anything else runs and the other chaos tests run on a machine that
    is busy only with what they start themselves."""
    def uses_station(item: pytest.Item) -> bool:
        return "station" in getattr(item, "fixturenames", ())

    items.sort(key=uses_station)  # stable: every other test keeps its place
