"""Start the station's processes, watch them, and stop them all cleanly.

Each child runs ``python -m myoreach.live ...`` in its own process group (so a Ctrl-C in the
terminal reaches the supervisor only, which then stops the children in order: SIGTERM, then
SIGKILL after ``grace_s``). Child output goes to one log file per child.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: Longest wait for a stopped child's remaining output [s].
DRAIN_TIMEOUT_S = 2.0


class ChildStartError(RuntimeError):
    """A child process did not come up."""


@dataclass
class Child:
    """One supervised process."""

    name: str
    argv: list[str]
    proc: asyncio.subprocess.Process
    log_path: Path
    expected_exit: bool = False
    ready: str = ""
    drain: asyncio.Task[None] | None = None
    """Copies the child's stdout to its log after the ready line (a full pipe would block
    the child); owned by the supervisor, ended in :meth:`Supervisor.stop`."""

    def last_line(self) -> str:
        """Last non-empty line of the child's log (its error, usually)."""
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""

    @property
    def returncode(self) -> int | None:
        """Exit code, ``None`` while running."""
        return self.proc.returncode


@dataclass
class Supervisor:
    """The children of one station.

    Args:
        log_dir: directory of the children's log files.
        env: environment of every child (``MYOREACH_*`` settings).
        grace_s: time a child has to exit after SIGTERM [s].
    """

    log_dir: Path
    env: Mapping[str, str]
    grace_s: float = 5.0
    children: dict[str, Child] = field(default_factory=dict)

    async def start(
        self,
        name: str,
        args: Sequence[str],
        ready_line: str | None = None,
        timeout: float = 60,
        command: Sequence[str] | None = None,
    ) -> Child:
        """Start ``python -m myoreach.live ARGS`` (or ``command ARGS``); with ``ready_line``,
        wait for that text on the child's stdout.

        Raises:
            ChildStartError: the child exited, or the line did not come within ``timeout`` [s].
        """
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        base = list(command) if command else [sys.executable, "-m", "myoreach.live"]
        argv = [*base, *args]
        log_path.write_bytes(b"")
        # append mode for the child too, so its stderr and the copied stdout never overwrite
        log = log_path.open("ab")
        proc = await asyncio.create_subprocess_exec(
            *argv,
            stdout=asyncio.subprocess.PIPE if ready_line else log,
            stderr=log,
            env={**os.environ, **self.env},
            start_new_session=True,
        )
        log.close()
        child = Child(name, argv, proc, log_path)
        self.children[name] = child
        if ready_line:
            assert proc.stdout is not None
            try:
                async with asyncio.timeout(timeout):
                    while True:
                        line = await proc.stdout.readline()
                        if not line:
                            raise ChildStartError(f"{name} exited: see {log_path}")
                        if ready_line in line.decode(errors="replace"):
                            child.ready = line.decode(errors="replace").strip()
                            break
            except TimeoutError as exc:
                raise ChildStartError(f"{name} not ready in {timeout} s: see {log_path}") from exc
            child.drain = asyncio.create_task(_copy_to_log(proc.stdout, log_path))
        return child

    def died(self) -> list[Child]:
        """Children that exited without being asked to."""
        return [
            c for c in self.children.values() if c.returncode is not None and not c.expected_exit
        ]

    async def watch(self, poll_s: float = 0.2) -> Child:
        """Wait until some child exits unexpectedly; return it."""
        while True:
            waits = {
                asyncio.ensure_future(c.proc.wait()): c
                for c in self.children.values()
                if c.returncode is None
            }
            if not waits:
                await asyncio.sleep(poll_s)
                continue
            done, pending = await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
            for t in pending:
                t.cancel()
            for t in done:
                child = waits[t]
                if not child.expected_exit:
                    return child

    async def stop(self, name: str) -> int | None:
        """Stop one child: SIGTERM to its group, SIGKILL after the grace time."""
        child = self.children[name]
        child.expected_exit = True
        if child.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.proc.pid, signal.SIGTERM)
            try:
                await asyncio.wait_for(child.proc.wait(), self.grace_s)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.proc.pid, signal.SIGKILL)
                await child.proc.wait()
        if child.drain is not None:
            # the pipe reaches EOF once the child's group is gone; never wait long for it
            with contextlib.suppress(TimeoutError, OSError):
                await asyncio.wait_for(child.drain, DRAIN_TIMEOUT_S)
            child.drain.cancel()
        return child.returncode

    async def stop_all(self, order: Sequence[str] | None = None) -> dict[str, int | None]:
        """Stop every child (in ``order`` first, the rest after); return their exit codes."""
        names = [n for n in (order or ()) if n in self.children]
        names += [n for n in reversed(list(self.children)) if n not in names]
        return {n: await self.stop(n) for n in names}


async def _copy_to_log(stream: asyncio.StreamReader, log_path: Path) -> None:
    """Append everything the child writes on ``stream`` to ``log_path`` until EOF."""
    with log_path.open("ab") as log:
        while chunk := await stream.read(65536):
            log.write(chunk)
            log.flush()
