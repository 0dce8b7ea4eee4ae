"""Helpers of the tests that run ``myoreach up`` as a child process: its output lines read
in a thread, waiting for a line or a condition, logging in to its REST API."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from typing import IO, Any, TypeVar

import httpx

T = TypeVar("T")


def read_lines(stream: IO[bytes], out: queue.Queue[str]) -> None:
    """Put every line of ``stream`` into ``out`` (decoded, stripped), then ``"<eof>"``."""
    for raw in iter(stream.readline, b""):
        out.put(raw.decode(errors="replace").rstrip())
    out.put("<eof>")


def wait_line(lines: queue.Queue[str], text: str, timeout: float, seen: list[str]) -> str:
    """The first line containing ``text`` within ``timeout`` [s] (every line read is added to
    ``seen``); fails with the output so far if ``up`` exited or the time ran out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            continue
        seen.append(line)
        if line == "<eof>":
            raise AssertionError("myoreach up exited:\n" + "\n".join(seen))
        if text in line:
            return line
    raise AssertionError(f"no {text!r} within {timeout} s:\n" + "\n".join(seen))


def until(cond: Callable[[], T], timeout: float, poll: float = 0.1) -> T:
    """``cond()``'s first truthy value within ``timeout`` [s], polled every ``poll`` [s];
    its last value otherwise."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(poll)
    return cond()


def log_in(api: httpx.Client, username: str, password: str) -> Any:
    """Log ``api`` in as ``username`` (bearer token in its headers); the token response."""
    r = api.post("/api/v1/auth/token", data={"username": username, "password": password})
    assert r.status_code == 200, r.text
    api.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
    return r.json()
