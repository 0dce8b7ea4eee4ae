"""Start the station's processes, keep them running, and stop them all cleanly.

Each child runs ``python -m myoreach.live ...`` in its own process group (so a Ctrl-C in the
terminal reaches the supervisor only, which then stops the children in order: SIGTERM, then
SIGKILL after ``grace_s``). Child output goes to one log file per child.

:meth:`Supervisor.supervise` restarts a child that dies, after a back-off that doubles with
each death (:class:`RestartPolicy`), within a restart budget: a child that dies more often
than that in the policy's window is given up (``failed``) and the others keep running.
Every change is reported to a callback (``myoreach up`` writes the station's health file,
:mod:`myoreach.live.station_health`, which the API and the dashboard read).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from myoreach.live.station_health import REFRESH_S, ChildHealth, ChildState

#: Longest wait for a stopped child's remaining output [s].
DRAIN_TIMEOUT_S = 2.0


class ChildStartError(RuntimeError):
    """A child process did not come up."""


@dataclass(frozen=True)
class RestartPolicy:
    """When a dead child is started again.

    Attributes:
        max_restarts: restarts allowed within ``window_s``; one more death gives it up.
        window_s: the budget's window [s].
        backoff_min_s: wait before the first restart [s]; doubles with each recent death.
        backoff_max_s: longest wait [s].
    """

    max_restarts: int = 5
    window_s: float = 600.0
    backoff_min_s: float = 0.5
    backoff_max_s: float = 10.0


@dataclass(frozen=True)
class ChildSpec:
    """How a child is started (kept to start it again)."""

    args: tuple[str, ...]
    ready_line: str | None
    timeout: float
    command: tuple[str, ...] | None
    env: tuple[tuple[str, str], ...] = ()
    """Environment of this child on top of the supervisor's (e.g. its own credential)."""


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
    spec: ChildSpec | None = None
    state: ChildState = "running"
    restarts: int = 0
    last_exit: int | None = None
    last_error: str = ""
    deaths: deque[float] = field(default_factory=deque)
    """Monotonic times of its recent deaths (for the restart budget)."""

    def health(self) -> ChildHealth:
        """What the station's health file says of this child."""
        running = self.state == "running" and self.returncode is None
        return ChildHealth(
            state=self.state, pid=self.proc.pid if running else 0, restarts=self.restarts,
            last_exit=self.last_exit, last_error=self.last_error[:500],
        )  # fmt: skip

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
    policy: RestartPolicy = field(default_factory=RestartPolicy)
    on_change: Callable[[dict[str, ChildHealth]], None] | None = None
    """Called with every child's health whenever one starts, dies, restarts or gives up."""
    say: Callable[[str], None] | None = None
    """Where the supervisor reports deaths and restarts (the terminal)."""

    async def start(
        self,
        name: str,
        args: Sequence[str],
        ready_line: str | None = None,
        timeout: float = 60,
        command: Sequence[str] | None = None,
        env: Mapping[str, str] | None = None,
    ) -> Child:
        """Start ``python -m myoreach.live ARGS`` (or ``command ARGS``); with ``ready_line``,
        wait for that text on the child's stdout. ``env`` is this child's own environment on
        top of the supervisor's (kept for its restarts).

        Raises:
            ChildStartError: the child exited, or the line did not come within ``timeout`` [s].
        """
        spec = ChildSpec(
            tuple(args),
            ready_line,
            timeout,
            tuple(command) if command else None,
            tuple((env or {}).items()),
        )
        return await self._launch(name, spec, fresh_log=True)

    async def _launch(self, name: str, spec: ChildSpec, fresh_log: bool) -> Child:
        """Start one child by its spec (a restart appends to its log)."""
        ready_line, timeout = spec.ready_line, spec.timeout
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        base = list(spec.command) if spec.command else [sys.executable, "-m", "myoreach.live"]
        argv = [*base, *spec.args]
        if fresh_log:
            log_path.write_bytes(b"")
        # append mode for the child too, so its stderr and the copied stdout never overwrite
        log = log_path.open("ab")
        proc = await asyncio.create_subprocess_exec(
            *argv,
            stdout=asyncio.subprocess.PIPE if ready_line else log,
            stderr=log,
            env={**os.environ, **self.env, **dict(spec.env)},
            start_new_session=True,
        )
        log.close()
        child = Child(name, argv, proc, log_path, spec=spec)
        old = self.children.get(name)
        if old is not None:
            child.restarts, child.deaths = old.restarts, old.deaths
            child.last_exit, child.last_error = old.last_exit, old.last_error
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
                        with log_path.open("ab") as f:  # what it said before: to its log
                            f.write(line)
            except TimeoutError as exc:
                with contextlib.suppress(ProcessLookupError):  # a hung child is not left
                    os.killpg(proc.pid, signal.SIGKILL)
                await proc.wait()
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

    def health(self) -> dict[str, ChildHealth]:
        """Every child's health, by name."""
        return {n: c.health() for n, c in self.children.items()}

    def _changed(self) -> None:
        if self.on_change is not None:
            self.on_change(self.health())

    def _say(self, text: str) -> None:
        if self.say is not None:
            self.say(text)

    async def supervise(self, refresh_s: float = REFRESH_S) -> None:
        """Keep every child running until cancelled (see the module docstring); report the
        children's health every ``refresh_s`` [s] even when nothing changes (a reader
        tells a live supervisor from a dead one by it)."""
        self._changed()
        async with asyncio.TaskGroup() as tg:
            for name in list(self.children):
                tg.create_task(self._keep(name), name=f"supervise-{name}")
            while True:
                await asyncio.sleep(refresh_s)
                self._changed()

    async def _keep(self, name: str) -> None:
        """Restart ``name`` whenever it dies, within the restart budget."""
        pol = self.policy
        while True:
            child = self.children[name]
            code = await child.proc.wait()
            if child.expected_exit:
                return
            if child.drain is not None:
                with contextlib.suppress(TimeoutError, OSError):
                    await asyncio.wait_for(child.drain, DRAIN_TIMEOUT_S)
                child.drain.cancel()
            now = time.monotonic()
            child.deaths.append(now)
            while child.deaths and now - child.deaths[0] > pol.window_s:
                child.deaths.popleft()
            child.last_exit = code
            child.last_error = child.last_line()
            if len(child.deaths) > pol.max_restarts:
                child.state = "failed"
                self._changed()
                self._say(f"{name} exited (code {code}) {len(child.deaths)} times in "
                          f"{pol.window_s:g} s: not restarted; see {child.log_path}")  # fmt: skip
                return
            child.state = "restarting"
            self._changed()
            wait = min(pol.backoff_max_s, pol.backoff_min_s * 2 ** (len(child.deaths) - 1))
            self._say(f"{name} exited (code {code}): restarting in {wait:g} s")
            await asyncio.sleep(wait)
            assert child.spec is not None
            child.state = "starting"
            self._changed()
            try:
                new = await self._launch(name, child.spec, fresh_log=False)
            except ChildStartError as exc:
                self._say(f"{name} did not come back: {exc}")
                continue  # its exit is seen at the top of the loop
            new.restarts = child.restarts + 1
            self._changed()

    async def stop(self, name: str) -> int | None:
        """Stop one child: SIGTERM to its group, SIGKILL after the grace time."""
        child = self.children[name]
        child.expected_exit = True
        child.state = "stopped"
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
