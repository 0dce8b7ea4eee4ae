"""A real API server (uvicorn in a thread) on 127.0.0.1 over a real SQLite file."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
from fastapi import FastAPI
from sqlalchemy.orm import Session, sessionmaker

from myoreach.api import ApiSettings, StationClient, create_app
from myoreach.services.passwords import Passwords
from myoreach.storage import User, make_engine, make_session_factory

PASSWORD = "correct-horse-battery"
JWT_SECRET = "test-secret-" + "x" * 40


@dataclass
class LiveServer:
    """A running API server and handles to its app and database."""

    url: str
    app: FastAPI
    settings: ApiSettings
    db: sessionmaker[Session]

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30.0)

    def user_id(self, username: str) -> int:
        """The id of the account ``username``."""
        with self.db() as db:
            user = db.query(User).filter_by(username=username).one()
            return int(user.id)

    def token(self, username: str, scope: str | None = None, password: str = PASSWORD) -> str:
        data = {"username": username, "password": password}
        if scope is not None:
            data["scope"] = scope
        with self.client() as c:
            r = c.post("/api/v1/auth/token", data=data)
        assert r.status_code == 200, r.text
        return str(r.json()["access_token"])


def start_server(
    tmp: Path, station: StationClient | None = None, **overrides: Any
) -> tuple[LiveServer, uvicorn.Server, threading.Thread]:
    """Start uvicorn on a free loopback port; create a clinician and an admin account."""
    options: dict[str, Any] = {
        "login_lockout_base_s": 0.01,
        "login_lockout_max_s": 0.05,
        "argon2_time_cost": 1,
        "argon2_memory_kib": 1024,
        "argon2_parallelism": 1,
        "max_body_bytes": 64 * 1024,
        "export_page_rows": 100,
    }
    settings = ApiSettings(data_dir=tmp, jwt_secret=JWT_SECRET, **(options | overrides))
    app = create_app(settings, station=station)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(
        uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on")
    )
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30.0
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("API server did not start")
        time.sleep(0.02)
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    pw = Passwords(time_cost=1, memory_kib=1024, parallelism=1)
    with factory() as db:
        for name, role in (("clin", "clinician"), ("admin", "admin")):
            db.add(User(username=name, password_hash=pw.hash(PASSWORD), role=role))
        db.add(
            User(
                username="gone",
                password_hash=pw.hash(PASSWORD),
                role="clinician",
                active=False,
            )
        )
        db.commit()
    return LiveServer(f"http://127.0.0.1:{port}", app, settings, factory), server, thread


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    srv, server, thread = start_server(tmp_path_factory.mktemp("api"))
    yield srv
    server.should_exit = True
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def clin_token(live: LiveServer) -> str:
    return live.token("clin")


@pytest.fixture(scope="module")
def admin_token(live: LiveServer) -> str:
    return live.token("admin")


@pytest.fixture(scope="module")
def clin(live: LiveServer, clin_token: str) -> Iterator[httpx.Client]:
    with live.client(clin_token) as c:
        yield c


@pytest.fixture(scope="module")
def admin(live: LiveServer, admin_token: str) -> Iterator[httpx.Client]:
    with live.client(admin_token) as c:
        yield c
