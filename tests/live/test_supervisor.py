"""The supervisor with real child processes: output after the ready line never blocks a child."""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path

from myoreach.live.supervisor import Supervisor

# Ready, then far more stdout than a pipe holds (64 KiB), then a line on stderr, then idle.
CHATTY = (
    "import sys, time\n"
    "print('child ready', flush=True)\n"
    "sys.stdout.write('x' * 500_000); sys.stdout.flush()\n"
    "print('stderr after the flood', file=sys.stderr, flush=True)\n"
    "time.sleep(60)\n"
)


def test_output_after_ready_line_is_drained_to_the_log(tmp_path: Path) -> None:
    async def go() -> tuple[str, int | None]:
        sup = Supervisor(tmp_path / "logs", {})
        child = await sup.start(
            "chatty", ["-c", CHATTY], ready_line="child ready", command=[sys.executable]
        )
        deadline = time.monotonic() + 20
        while "stderr after the flood" not in child.log_path.read_text(errors="replace"):
            assert time.monotonic() < deadline, "the child is blocked on its stdout pipe"
            await asyncio.sleep(0.1)
        codes = await sup.stop_all()
        return child.log_path.read_text(), codes["chatty"]

    log, code = asyncio.run(go())
    assert log.count("x") == 500_000  # all of stdout, nothing overwritten by stderr
    assert "stderr after the flood" in log
    assert code is not None and code != 0  # ended by SIGTERM


def test_a_dead_child_is_restarted_within_its_budget_then_given_up(tmp_path: Path) -> None:
    """A child that dies is started again after a back-off; past the restart budget it is
    given up (``failed``) while the others keep running; every change reaches the health
    callback."""
    from myoreach.live.station_health import read_health, write_health
    from myoreach.live.supervisor import RestartPolicy

    marker = tmp_path / "starts"
    crashy = (
        "import pathlib, sys, time\n"
        f"p = pathlib.Path({str(marker)!r}); p.write_text(p.read_text() + 'x' if p.exists() "
        "else 'x')\n"
        "print('up', flush=True)\n"
        "time.sleep(0.2); sys.exit(3)\n"
    )
    steady = "import time\nprint('up', flush=True)\ntime.sleep(60)\n"
    states: list[dict[str, str]] = []

    def changed(children) -> None:  # type: ignore[no-untyped-def]
        states.append({n: c.state for n, c in children.items()})
        write_health(tmp_path, children)

    async def go() -> tuple[str, int, str, int | None]:
        sup = Supervisor(
            tmp_path / "logs", {}, on_change=changed,
            policy=RestartPolicy(max_restarts=2, window_s=60, backoff_min_s=0.05,
                                 backoff_max_s=0.2),
        )  # fmt: skip
        await sup.start("crashy", ["-c", crashy], ready_line="up", command=[sys.executable])
        await sup.start("steady", ["-c", steady], ready_line="up", command=[sys.executable])
        task = asyncio.create_task(sup.supervise(refresh_s=0.1))
        deadline = time.monotonic() + 30
        while sup.children["crashy"].state != "failed":
            assert time.monotonic() < deadline, states[-3:]
            await asyncio.sleep(0.05)
        steady_alive = sup.children["steady"].returncode is None
        health = read_health(tmp_path)
        task.cancel()
        await sup.stop_all()
        crashy_child = sup.children["crashy"]
        return health.state, crashy_child.restarts, health.message, (
            crashy_child.last_exit if steady_alive else None)  # fmt: skip

    state, restarts, message, last_exit = asyncio.run(go())
    assert marker.read_text() == "xxx"  # started, then restarted twice, then given up
    assert restarts == 2 and last_exit == 3  # and the steady child kept running
    assert state == "failed" and "crashy" in message
    assert any(s.get("crashy") == "restarting" for s in states)


def test_health_file_is_private_and_goes_stale_without_its_supervisor(tmp_path: Path) -> None:
    import os

    from myoreach.live.station_health import (
        STALE_S,
        ChildHealth,
        health_path,
        read_health,
        write_health,
    )

    assert read_health(tmp_path).state == "unknown"
    written = write_health(tmp_path, {"relay": ChildHealth(state="running", pid=1)})
    assert oct(os.stat(health_path(tmp_path)).st_mode & 0o777) == "0o600"
    assert read_health(tmp_path).state == "ok"
    assert read_health(tmp_path, now=written.updated + STALE_S + 1).state == "stopped"
    health_path(tmp_path).write_text("{not json")
    assert read_health(tmp_path).state == "unknown"
