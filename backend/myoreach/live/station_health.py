"""The station's health as its supervisor sees it: one small JSON file any process can read.

The supervisor of ``myoreach up`` rewrites ``<data_dir>/run/station.json`` (mode 0600,
atomically: a temporary file renamed over it) whenever a child starts, dies, is restarted
or gives up, and every :data:`REFRESH_S` seconds otherwise. The API's health endpoint and
the dashboard's banner read it with :func:`read_health`; a file older than
:data:`STALE_S` means the supervisor itself is gone.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Final, Literal

import msgspec

#: Period of the supervisor's rewrite when nothing changes [s].
REFRESH_S: Final[float] = 2.0
#: A file not rewritten for this long is stale (no supervisor) [s].
STALE_S: Final[float] = 10.0

ChildState = Literal["starting", "running", "restarting", "failed", "stopped"]
StationState = Literal["ok", "degraded", "failed", "stopped", "unknown"]


class ChildHealth(msgspec.Struct, kw_only=True):
    """One supervised process.

    Attributes:
        state: ``running``; ``restarting`` (it died, the supervisor restarts it after a
            back-off); ``failed`` (it died more often than the restart budget allows: not
            restarted any more); ``stopped`` (the station is shutting down).
        pid: process id while it runs (0 otherwise).
        restarts: restarts so far.
        last_exit: exit code of its last death (``None``: never died).
        last_error: last line of its log at its last death.
    """

    state: ChildState
    pid: int = 0
    restarts: int = 0
    last_exit: int | None = None
    last_error: str = ""


class StationHealth(msgspec.Struct, kw_only=True):
    """The whole station.

    Attributes:
        state: ``ok`` (every child runs), ``degraded`` (one is restarting), ``failed`` (one
            gave up), ``stopped`` (shut down, or the file is stale: no supervisor),
            ``unknown`` (no station has run here).
        updated: wall-clock time of the last rewrite [s since the epoch].
        children: by name (``relay``, ``robot``, ``host``, ``sensor``, ``recorder``, ``api``,
            ``dashboard``).
        message: one line for the clinician.
    """

    state: StationState
    updated: float = 0.0
    children: dict[str, ChildHealth] = msgspec.field(default_factory=dict)
    message: str = ""


def health_path(data_dir: Path) -> Path:
    """Where the station's health file lives."""
    return data_dir / "run" / "station.json"


def station_state(children: dict[str, ChildHealth]) -> tuple[StationState, str]:
    """The station's state and one line for the clinician, from its children's."""
    failed = sorted(n for n, c in children.items() if c.state == "failed")
    restarting = sorted(n for n, c in children.items() if c.state in ("restarting", "starting"))
    if failed:
        return "failed", (
            f"station failed: {', '.join(failed)} stopped for good after repeated crashes "
            "(see the logs; restart the station)"
        )
    if restarting:
        return "degraded", f"station degraded: restarting {', '.join(restarting)}"
    if children and all(c.state == "stopped" for c in children.values()):
        return "stopped", "station stopped"
    return "ok", "station ok"


def write_health(data_dir: Path, children: dict[str, ChildHealth]) -> StationHealth:
    """Rewrite the health file atomically (mode 0600) from the children's states."""
    state, message = station_state(children)
    health = StationHealth(state=state, updated=time.time(), children=children, message=message)
    path = health_path(data_dir)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(msgspec.json.encode(health))
    os.replace(tmp, path)
    return health


def read_health(data_dir: Path, now: float | None = None) -> StationHealth:
    """The station's health; ``unknown`` without a file, ``stopped`` when it is stale or
    unreadable."""
    path = health_path(data_dir)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return StationHealth(state="unknown", message="no station supervisor has run here")
    except OSError as exc:
        return StationHealth(state="unknown", message=f"station health unreadable: {exc}")
    try:
        health = msgspec.json.decode(raw, type=StationHealth)
    except (msgspec.DecodeError, msgspec.ValidationError, json.JSONDecodeError) as exc:
        return StationHealth(state="unknown", message=f"station health unreadable: {exc}")
    age = (time.time() if now is None else now) - health.updated
    if age > STALE_S and health.state != "stopped":
        return StationHealth(
            state="stopped", updated=health.updated, children=health.children,
            message=f"no word from the station supervisor for {age:.0f} s",
        )  # fmt: skip
    return health
