"""``myoreach bench soak``: a long closed-loop session through the real processes, on a
machine kept busy on purpose, and what it cost.

:class:`LoadGenerator` starts ``n`` busy-loop processes (bounded: each stops by itself after
its deadline, even if nobody stops it), the station's processes run a session as
``myoreach session`` does (:func:`myoreach.live.session_runner.run_session`), and a
:class:`ProcessProbe` samples every station process's resident memory, CPU time and nice
value. The report gives the peer link losses, the end-to-end latency (sensor sends an EMG
chunk → the robot applies the intent), the EMG the sensor sent against the EMG stored (by
the source's sample indices: the stored range, and what was sent after the session ended),
each process's memory growth, its CPU use [% of a core] and the nice value it runs at (the
station's time-critical processes ask for ``LiveSettings.realtime_nice``; without
``CAP_SYS_NICE`` they keep 0, see :mod:`myoreach.live.priority`).
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import psutil

from myoreach.live.session_runner import SessionRequest, run_session
from myoreach.live.settings import LiveSettings

#: Processes of the station, by the sub-command in their command line.
ROLES: Final[dict[str, str]] = {
    "relay": "relay",
    "robot-process": "robot",
    "host-process": "host",
    "recorder-process": "recorder",
    "virtual-patient": "sensor",
}


def _spin(deadline: float) -> None:
    """Burn one core until ``deadline`` (monotonic [s])."""
    x = 0
    while time.monotonic() < deadline:
        x += 1


class LoadGenerator:
    """``n`` busy-loop processes for at most ``max_s`` [s] (a context manager).

    Args:
        n: processes (each keeps one core busy).
        max_s: each stops by itself after this long [s].
    """

    def __init__(self, n: int, max_s: float) -> None:
        if n < 0 or not max_s > 0:
            raise ValueError("n must be >= 0 and max_s > 0")
        self.n = n
        self.max_s = max_s
        self._procs: list[mp.process.BaseProcess] = []

    def __enter__(self) -> LoadGenerator:
        ctx = mp.get_context("spawn")
        deadline = time.monotonic() + self.max_s
        for _ in range(self.n):
            proc = ctx.Process(target=_spin, args=(deadline,), daemon=True)
            proc.start()
            self._procs.append(proc)
        return self

    def __exit__(self, *exc: object) -> None:
        for proc in self._procs:
            proc.terminate()
        for proc in self._procs:
            proc.join(5)
        self._procs = []


@dataclass
class ProcessProbe:
    """Resident memory, CPU time and nice value of this process's station children, sampled
    every ``period_s``."""

    period_s: float = 5.0
    samples: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    """role → [(monotonic time [s], RSS [MiB], CPU time user + system [s])]."""
    nice: dict[str, int] = field(default_factory=dict)
    """role → its nice value when last sampled (the priority it got)."""
    t_session: float | None = None
    """When the session started (monotonic [s]): growth is counted from then, not from
    the processes' start-up (imports, models), which takes long on a busy machine."""

    def session_started(self) -> None:
        """Mark the session's start (now)."""
        self.t_session = time.monotonic()

    async def run(self) -> None:
        me = psutil.Process()
        while True:
            now = time.monotonic()
            for child in me.children(recursive=True):
                try:
                    cmd = " ".join(child.cmdline())
                    rss = child.memory_info().rss / 2**20
                    cpu = child.cpu_times()
                    nice = child.nice()
                except (psutil.NoSuchProcess, psutil.AccessDenied):
                    continue
                role = next((r for k, r in ROLES.items() if f" {k}" in f" {cmd} "), None)
                if role is not None:
                    self.samples.setdefault(role, []).append((now, rss, cpu.user + cpu.system))
                    self.nice[role] = int(nice)
            await asyncio.sleep(self.period_s)

    def _settled(self, warm_up_s: float) -> dict[str, list[tuple[float, float, float]]]:
        """Per role: the samples from ``warm_up_s`` [s] after the session's start (the first
        sample without a start mark; the last one if none is that late)."""
        out = {}
        for role, xs in self.samples.items():
            t0 = self.t_session if self.t_session is not None else xs[0][0]
            out[role] = [x for x in xs if x[0] - t0 >= warm_up_s] or [xs[-1]]
        return out

    def growth(self, warm_up_s: float) -> dict[str, dict[str, float]]:
        """Per role: RSS ``warm_up_s`` [s] after the session's start, at the end, and the
        growth [MiB]."""
        return {role: {"start_mib": xs[0][1], "end_mib": xs[-1][1],
                       "growth_mib": xs[-1][1] - xs[0][1]}
                for role, xs in self._settled(warm_up_s).items()}  # fmt: skip

    def cpu_percent(self, warm_up_s: float) -> dict[str, float]:
        """Per role: CPU used over the settled samples [% of one core] (NaN: one sample)."""
        out = {}
        for role, xs in self._settled(warm_up_s).items():
            span = xs[-1][0] - xs[0][0]
            out[role] = 100.0 * (xs[-1][2] - xs[0][2]) / span if span > 0 else float("nan")
        return out


async def run_soak(
    minutes: float,
    load: int,
    mode: str,
    path: str,
    data_dir: Path,
    database_url: str,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """One session of ``minutes`` under ``load`` busy processes; the soak's figures."""
    seconds = 60.0 * minutes
    req = SessionRequest(mode=mode, path=path, duration=seconds, database_url=database_url,
                         data_dir=data_dir)  # fmt: skip
    probe = ProcessProbe(period_s=max(1.0, min(10.0, seconds / 30)))

    def said(message: str) -> None:
        if message.startswith("pass:"):  # the session is on (run_session's own line)
            probe.session_started()
        say(message)

    with LoadGenerator(load, seconds + 600.0):
        sampling = asyncio.create_task(probe.run())
        try:
            report = await run_session(req, said)
        finally:
            sampling.cancel()
    warm_up = min(30.0, seconds / 4)
    sent = report.get("sensor", {}).get("samples_sent")
    rec = report.get("recorder", {})
    lat = report.get("latency_ms", {})
    return {
        "minutes": minutes,
        "load_processes": load,
        "status": report.get("status"),
        "pass_status": report.get("pass_status"),
        "peer_link_losses": report.get("peer_link_losses"),
        "relay_peers_timed_out": report.get("relay_peers_timed_out"),
        "journal_lost": report.get("journal_lost"),
        "latency_ms": {"p50": lat.get("p50"), "p99": lat.get("p99"), "max": lat.get("max")},
        "emg_samples_sent": sent,
        "emg_samples_stored": report.get("emg_samples_recorded"),
        "emg_samples_spanned": report.get("emg_samples_spanned"),
        "emg_first_index": rec.get("emg_first_index"),
        "emg_next_index": rec.get("emg_next_index"),
        "data_gaps": report.get("data_gaps"),
        "host_gaps": report.get("host", {}).get("gaps"),
        "intents_applied": report.get("intents_applied"),
        "intents_sent": report.get("intents_sent"),
        "robot_overruns": report.get("robot", {}).get("overruns"),
        "robot_skipped_s": report.get("robot", {}).get("skipped_s"),
        "emg_age_max_ms": report.get("robot", {}).get("emg_age_max_ms"),
        "memory": probe.growth(warm_up_s=warm_up),
        "cpu_percent": probe.cpu_percent(warm_up_s=warm_up),
        "nice": dict(probe.nice),
        "realtime_nice": LiveSettings().realtime_nice,
        "session_id": report.get("session_id"),
        "metrics": report.get("metrics"),
    }
