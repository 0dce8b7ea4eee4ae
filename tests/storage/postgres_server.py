"""A throw-away PostgreSQL server for the tests: ``initdb`` into a temporary folder, listening
on 127.0.0.1 at a free port, stopped and removed afterwards. Uses the Debian server binaries
(``scripts/ensure_postgres.sh`` installs them where they are missing)."""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _bin(name: str) -> str:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}")) or (
        [w] if (w := shutil.which(name)) else []
    )
    if not found:
        raise RuntimeError(
            f"PostgreSQL's {name} not found: run scripts/ensure_postgres.sh "
            "(apt-get install postgresql)"
        )
    return found[-1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def postgres_server() -> Iterator[str]:
    """Run a PostgreSQL server for the duration of the block; yield its SQLAlchemy URL.

    The cluster lives in a fresh folder under the system temporary directory (pytest's own
    folders are private to root, which the ``postgres`` user could not enter)."""
    workdir = Path(tempfile.mkdtemp(prefix="myoreach-pg-"))
    try:
        yield from _serve(workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def _serve(workdir: Path) -> Iterator[str]:
    data = workdir / "pgdata"
    data.mkdir(parents=True)
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses to run as root: run the server as 'postgres'
        shutil.chown(workdir, "postgres")
        shutil.chown(data, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    port = _free_port()
    run = {"check": True, "capture_output": True, "text": True, "timeout": 120}
    subprocess.run(
        [*as_user, _bin("initdb"), "-D", str(data), "-A", "trust", "-U", "myoreach"], **run
    )
    options = f"-p {port} -k {data} -c listen_addresses=127.0.0.1 -c fsync=off"
    pg_ctl = _bin("pg_ctl")
    # -l: the server's output goes to a file, so nothing holds our pipes open.
    log = workdir / "server.log"
    subprocess.run(
        [*as_user, pg_ctl, "-D", str(data), "-l", str(log), "-o", options, "-w", "start"], **run
    )
    try:
        yield f"postgresql+psycopg://myoreach@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run(
            [*as_user, pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"],
            capture_output=True,
            timeout=60,
        )
