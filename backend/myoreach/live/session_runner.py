"""One complete session through the real processes and sockets (``myoreach session``).

The runner prepares the database (migrations, the virtual patient and its registered model:
trained once if missing) and plans a one-pass session through the services layer, starts
relay, robot, host, station recorder and virtual-patient sensor as separate processes,
joins the relay itself (role ``api``) and asks the station to run the session with a pass
of ``duration`` seconds. The station's session service (in the recorder) waits for the
host's models, brings the handle to the path's start, runs the pass, stores it and ends the
session; the runner waits for that end, collects the pass's metrics and the processes'
counters, stops everything and returns one JSON-able report.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import secrets
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import func, select

from myoreach import protocol as p
from myoreach.live.conductor import HOST_READY_S, START_WAIT_S
from myoreach.live.peer import Peer
from myoreach.live.settings import LiveSettings
from myoreach.live.supervisor import ChildStartError, Supervisor

STATION_ROLES = ("robot", "host", "recorder", "sensor")


class SessionError(RuntimeError):
    """The session could not be run (a process did not start, the database is unusable...)."""


@dataclass(frozen=True)
class SessionRequest:
    """What to run.

    Attributes:
        mode: ``open-loop`` or ``closed-loop``.
        path: task path name.
        duration: duration of the pass [s].
        database_url: SQLAlchemy URL of the database.
        data_dir: directory of models, caches and logs.
        relay_port: port of the session's relay (``None``: a free one).
        token: station token of the session (``None``: a random one).
    """

    mode: str
    path: str
    duration: float
    database_url: str
    data_dir: Path
    relay_port: int | None = None
    token: str | None = None


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (for a private relay)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def private_station(
    data_dir: Path,
    database_url: str,
    station_id: str,
    log_name: str,
    relay_port: int | None = None,
    token: str | None = None,
    virtual_seed: int = 0,
) -> tuple[Supervisor, str, str]:
    """A supervisor for a station of one's own (a measurement, ``myoreach session``): its
    children get the data directory, the database, a relay port (``None``: a free one), a
    station token (``None``: a random one) and the virtual patient's seed; logs in
    ``<data_dir>/logs/<log_name>``.

    Returns:
        The supervisor (nothing started yet), the relay's URL and the station token.
    """
    port = relay_port or free_port()
    secret = token or secrets.token_urlsafe(16)
    env = {
        "MYOREACH_DATA_DIR": str(data_dir),
        "MYOREACH_DATABASE_URL": database_url,
        "MYOREACH_RELAY_PORT": str(port),
        "MYOREACH_STATION_TOKEN": secret,
        "MYOREACH_STATION_ID": station_id,
        "MYOREACH_VIRTUAL_SEED": str(virtual_seed),
    }
    return Supervisor(data_dir / "logs" / log_name, env), f"ws://127.0.0.1:{port}", secret


def prepare_station(
    data_dir: Path,
    database_url: str,
    say: Callable[[str], None],
    close_running: bool = False,
    seed: int | None = None,
) -> int:
    """Migrate the database and make sure the virtual patient (of ``seed``; default the
    settings', ``MYOREACH_VIRTUAL_SEED``) has a registered model; with ``close_running``,
    close the sessions a crash left running (a station starting up).

    Returns:
        The virtual patient's id.
    """
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.processes import grid_cache
    from myoreach.live.recorder import ABANDONED_REASON
    from myoreach.live.virtual_model import ensure_virtual_model, virtual_patient_code
    from myoreach.live.virtual_source import load_or_build_grid
    from myoreach.services.patients import station_patient
    from myoreach.services.sessions import close_abandoned
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    settings = LiveSettings(data_dir=data_dir, database_url=database_url)
    seed = settings.virtual_seed if seed is None else seed
    upgrade_database(database_url)
    engine = make_engine(database_url)
    try:
        factory = make_session_factory(engine)
        if close_running:
            with factory() as db:
                closed = close_abandoned(db, reason=ABANDONED_REASON)
            if closed:
                say(f"closed {len(closed)} session(s) left running: {closed} (interrupted)")
        with factory() as db:
            patient_id = station_patient(db, virtual_patient_code(seed),
                                         "the virtual patient").id  # fmt: skip
        say("virtual patient: activation grid")
        grid = load_or_build_grid(grid_cache(settings))
        say("virtual patient: registered model (trained once if missing)")
        config = HostConfig(preprocess=PreprocessConfig(notch_hz=settings.mains_hz))
        ensure_virtual_model(engine, data_dir / "models", patient_id, grid, config, seed=seed)
    finally:
        engine.dispose()
    return patient_id


def prepare(req: SessionRequest, say: Callable[[str], None]) -> tuple[int, int]:
    """:func:`prepare_station`, then a planned one-pass session; returns (session, patient)."""
    from myoreach.services.sessions import plan_session
    from myoreach.storage import make_engine, make_session_factory

    patient_id = prepare_station(req.data_dir, req.database_url, say)
    engine = make_engine(req.database_url)
    try:
        with make_session_factory(engine)() as db:
            s = plan_session(db, patient_id=patient_id, clinician_id=None, mode=req.mode,
                             path=req.path, passes=1, actor="myoreach session")  # fmt: skip
            session_id = int(s.id)
    finally:
        engine.dispose()
    return session_id, patient_id


async def run_session(req: SessionRequest, say: Callable[[str], None]) -> dict[str, Any]:
    """Run the session; return the report (see ``myoreach session --help``)."""
    session_id, patient_id = await asyncio.to_thread(prepare, req, say)
    sup, url, token = private_station(
        req.data_dir, req.database_url, f"session-{session_id}", f"session_{session_id:06d}",
        req.relay_port, req.token,
    )  # fmt: skip
    report: dict[str, Any] = {}
    try:
        say("starting relay, robot, host, recorder, virtual patient")
        await sup.start("relay", ["relay"], ready_line="relay listening")
        await sup.start("robot", ["robot-process", "--mode", req.mode])
        await sup.start("host", ["host-process", "--patient-id", str(patient_id)])
        await sup.start("recorder", ["recorder-process"])
        await sup.start("sensor", ["virtual-patient", "--path", req.path, "--wait-for-trial"])
        try:
            report = await _drive(req, (session_id, patient_id), sup, url, token, say)
        except BaseExceptionGroup as group:  # from the task group: report the first reason
            match, _ = group.split((SessionError, TimeoutError))
            if match is None:
                raise
            first = match.exceptions[0]
            raise SessionError(str(first) or type(first).__name__) from first
    except ChildStartError as exc:
        raise SessionError(str(exc)) from exc
    finally:
        await sup.stop_all(order=("sensor", "host", "robot", "recorder", "relay"))
        await asyncio.to_thread(_close_if_open, req.database_url, session_id)
    report.update(await asyncio.to_thread(_db_report, req.database_url, session_id))
    return report


async def _drive(
    req: SessionRequest,
    ids: tuple[int, int],
    sup: Supervisor,
    url: str,
    token: str,
    say: Callable[[str], None],
) -> dict[str, Any]:
    session_id, patient_id = ids
    topics = ["presence", "relay.stats", "trial.result", "session.event", "intent"]
    # the runner is not safety-critical: a lenient timeout keeps its view through load spikes
    peer = Peer(url, "api", token, name="session-runner", subscribe=topics, timeout_s=5.0)
    seen = _Seen(session_id)
    async with asyncio.TaskGroup() as tg:
        link = tg.create_task(peer.run())
        collector = tg.create_task(seen.collect(peer))
        try:
            await peer.wait_connected(10)
            say("waiting for the station's processes")
            async with asyncio.timeout(120):
                while not all(peer.alive(r) for r in STATION_ROLES):
                    _raise_if_died(sup, "during start-up")
                    await asyncio.sleep(0.05)
            peer.publish(p.StartSession(
                session_id=session_id, patient_id=patient_id, mode=req.mode,  # type: ignore[arg-type]
                path=req.path, passes=1, pass_duration_s=req.duration, by="myoreach session",
            ))  # fmt: skip
            say(f"pass: {req.path}, {req.mode}, {req.duration:g} s (after the host's models "
                "are in and the handle is at the start)")  # fmt: skip
            limit = HOST_READY_S + START_WAIT_S + req.duration + 30.0
            async with asyncio.timeout(limit):
                while seen.end is None:
                    if seen.refused is not None:
                        raise SessionError(f"the station refused the session: {seen.refused}")
                    if sup.died() and not peer.alive("recorder"):
                        _raise_if_died(sup, "during the session")
                    await asyncio.sleep(0.05)
            # the host and the robot answer the session's end with their counters
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(10):
                    while any(
                        peer.alive(role) and role not in seen.stats
                        for role in ("host", "robot", "recorder", "sensor")
                    ):
                        await asyncio.sleep(0.05)
            await asyncio.sleep(1.1)  # one more relay stats period
        finally:
            collector.cancel()
            link.cancel()
    lost = sorted({r for r in seen.lost if not peer.alive(r)} | {c.name for c in sup.died()})
    return seen.report(lost)


def _raise_if_died(sup: Supervisor, when: str) -> None:
    if sup.died():
        child = sup.died()[0]
        raise SessionError(
            f"{child.name} exited {when}: {child.last_line()} (log: {child.log_path})"
        )


class _Seen:
    """What the runner's peer saw during the session."""

    def __init__(self, session_id: int) -> None:
        self.session_id = session_id
        self.result: p.TrialResult | None = None
        self.end: p.SessionEnd | None = None
        self.refused: str | None = None
        self.stats: dict[str, dict[str, Any]] = {}
        self.relay: p.RelayStats | None = None
        self.intents = 0
        self.stage_ms: dict[str, list[float]] = {}
        self.lost: list[str] = []
        self.reconnects = 0
        self.gaps: list[p.DataGap] = []

    async def collect(self, peer: Peer) -> None:
        from myoreach.live.host_service import STAGES

        sid = self.session_id
        while True:
            m = await peer.recv()
            if isinstance(m, p.TrialResult) and m.session_id == sid:
                self.result = m
            elif isinstance(m, p.SessionEnd) and m.session_id == sid:
                self.end = m
            elif isinstance(m, p.CommandRefused) and m.session_id == sid:
                if m.command == "start_session":
                    self.refused = m.reason
            elif isinstance(m, p.RelayStats):
                self.relay = m
            elif isinstance(m, p.PeerStats) and m.session_id == sid:
                self.stats[m.role] = dict(m.counters)
            elif isinstance(m, p.DataGap) and m.session_id == sid:
                self.gaps.append(m)
            elif isinstance(m, p.Intent):
                self.intents += 1
                for a, b in itertools.pairwise(STAGES):
                    if a in m.stamps and b in m.stamps:
                        self.stage_ms.setdefault(f"{a}->{b}", []).append(
                            (m.stamps[b] - m.stamps[a]) * 1e3
                        )
                self.stage_ms.setdefault("published->runner", []).append(
                    (time.monotonic() - m.stamps.get("published", m.t_mono)) * 1e3
                )
            elif isinstance(m, p.PeerStatus) and not m.alive and m.role in STATION_ROLES:
                self.lost.append(m.role)
                self.reconnects += 1

    def report(self, lost: list[str]) -> dict[str, Any]:
        host = self.stats.get("host", {})
        robot = self.stats.get("robot", {})
        lat = robot.get("latency_ms", {})
        return {
            "metrics": dict(self.result.metrics) if self.result else None,
            "pass_status": self.result.status if self.result else None,
            "end_reason": self.end.reason if self.end else "the session did not end",
            "intents_sent": host.get("intents"),
            "intents_received_by_runner": self.intents,
            "intents_applied": robot.get("intents_applied"),
            "frames_rejected": self.relay.frames_rejected if self.relay else None,
            "frames_dropped": self.relay.frames_dropped if self.relay else None,
            "journal_lost": self.relay.journal_lost if self.relay else None,
            "relay_peers_timed_out": self.relay.peers_timed_out if self.relay else None,
            "latency_ms": {"p50": lat.get("p50"), "p99": lat.get("p99"), "max": lat.get("max"),
                           "from": "sensor sends EMG chunk -> robot applies intent"},
            "stage_latency_ms": {
                k: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99))}
                for k, v in self.stage_ms.items()
            },
            "host": host,
            "robot": {k: v for k, v in robot.items() if k != "latency_ms"},
            "recorder": self.stats.get("recorder", {}),
            "sensor": self.stats.get("sensor", {}),
            "data_gaps": len(self.gaps),
            "lost_processes": lost,
            "peer_link_losses": self.reconnects,
        }  # fmt: skip


def _close_if_open(url: str, session_id: int) -> None:
    """A session the station could not end (it crashed) is closed as interrupted."""
    from myoreach.services.sessions import finish_session
    from myoreach.storage import make_engine, make_session_factory

    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as db:
            finish_session(db, session_id, "interrupted",
                           reason="the session's processes stopped before it ended")  # fmt: skip
    finally:
        engine.dispose()


def _db_report(url: str, session_id: int) -> dict[str, Any]:
    """What the database holds of the session: status, rows, and the EMG's span."""
    from myoreach.storage import (
        EmgChunk,
        IntentRow,
        RobotSample,
        TrainingSession,
        make_engine,
    )

    engine = make_engine(url)
    try:
        with engine.connect() as c:
            status, reason = c.execute(
                select(TrainingSession.status, TrainingSession.end_reason).where(
                    TrainingSession.id == session_id
                )
            ).one()
            emg, first, last, fs = c.execute(
                select(
                    func.coalesce(func.sum(EmgChunk.n_samples), 0),
                    func.min(EmgChunk.t0),
                    func.max(EmgChunk.t0 + EmgChunk.n_samples / EmgChunk.fs),
                    func.max(EmgChunk.fs),
                ).where(EmgChunk.session_id == session_id)
            ).one()
            robot = c.scalar(
                select(func.count())
                .select_from(RobotSample)
                .where(RobotSample.session_id == session_id)
            )
            intents = c.scalar(
                select(func.count())
                .select_from(IntentRow)
                .where(IntentRow.session_id == session_id)
            )
    finally:
        engine.dispose()
    span = 0 if first is None else round((last - first) * fs)
    return {
        "session_id": session_id,
        "status": status,
        "session_end_reason": reason,
        "emg_samples_recorded": int(emg or 0),
        "emg_samples_spanned": int(span),
        "robot_samples_recorded": int(robot or 0),
        "intents_recorded": int(intents or 0),
    }
