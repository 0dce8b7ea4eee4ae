"""The live station as real processes for the dashboard tests: a relay, then the children."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from myoreach.live.session_runner import free_port


@contextmanager
def station_processes(
    data_dir: Path,
    database_url: str,
    token: str,
    children: Sequence[Sequence[str]],
    env: Mapping[str, str] | None = None,
) -> Iterator[str]:
    """Start ``myoreach.live relay`` on a free loopback port, wait for it to listen, start
    each of ``children`` (``myoreach.live`` sub-commands with their arguments); yield the
    relay URL; terminate them all (children first) on exit."""
    port = free_port()
    full_env = {
        **os.environ,
        **(env or {}),
        "MYOREACH_DATA_DIR": str(data_dir),
        "MYOREACH_DATABASE_URL": database_url,
        "MYOREACH_RELAY_PORT": str(port),
        "MYOREACH_STATION_TOKEN": token,
    }
    base = [sys.executable, "-m", "myoreach.live"]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        relay = subprocess.Popen([*base, "relay"], env=full_env, stdout=subprocess.PIPE)
        procs.append(relay)
        assert relay.stdout is not None
        assert b"relay listening" in relay.stdout.readline()
        for args in children:
            procs.append(subprocess.Popen([*base, *args], env=full_env))
        yield f"ws://127.0.0.1:{port}"
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
