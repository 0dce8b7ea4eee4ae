"""One complete session through the real processes and sockets (``myoreach session``).

The runner prepares the database (migrations, a session row for the virtual patient, the
patient's registered model: trained once if missing), starts relay, robot, host, recorder and
virtual-patient sensor as separate processes, joins the relay itself (role ``api``),
announces the session (``session_start`` with mode, path and patient) and waits for the host
to report the patient's models ready, starts the trial, lets it run for ``duration`` seconds,
ends it, collects the trial metrics and the processes' counters, stops everything and
returns one JSON-able report.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import secrets
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import func, select

from myoreach.channels import EMG_FS
from myoreach.live import protocol as p
from myoreach.live.host_status import HOST_STATUS_KIND, HostStatus, decode_status
from myoreach.live.peer import Peer
from myoreach.live.settings import LiveSettings
from myoreach.live.supervisor import ChildStartError, Supervisor

STATION_ROLES = ("robot", "host", "recorder", "sensor")
#: Longest wait for the host to load the session's patient models [s].
HOST_READY_TIMEOUT_S = 60.0


class SessionError(RuntimeError):
    """The session could not be run (a process did not start, the database is unusable...)."""


@dataclass(frozen=True)
class SessionRequest:
    """What to run.

    Attributes:
        mode: ``open-loop`` or ``closed-loop``.
        path: task path name.
        duration: trial duration [s].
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


def prepare_station(data_dir: Path, database_url: str, say: Callable[[str], None]) -> int:
    """Migrate the database and make sure the virtual patient has a registered model.

    Returns:
        The virtual patient's id.
    """
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.processes import grid_cache
    from myoreach.live.virtual_model import VIRTUAL_PATIENT_CODE, ensure_virtual_model
    from myoreach.live.virtual_source import load_or_build_grid
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import Patient, make_engine, make_session_factory, upgrade_database

    settings = LiveSettings(data_dir=data_dir, database_url=database_url)
    upgrade_database(database_url)
    engine = make_engine(database_url)
    try:
        factory = make_session_factory(engine)
        with factory.begin() as db:
            patient = db.scalars(select(Patient).filter_by(code=VIRTUAL_PATIENT_CODE)).first()
            if patient is None:
                patient = Patient(code=VIRTUAL_PATIENT_CODE, notes="the virtual patient")
                db.add(patient)
                db.flush()
            patient_id = int(patient.id)
        say("virtual patient: activation grid")
        grid = load_or_build_grid(grid_cache(settings))
        say("virtual patient: registered model (trained once if missing)")
        config = HostConfig(preprocess=PreprocessConfig(notch_hz=settings.mains_hz))
        ensure_virtual_model(engine, data_dir / "models", patient_id, grid, config)
    finally:
        engine.dispose()
    return patient_id


def prepare(req: SessionRequest, say: Callable[[str], None]) -> tuple[int, int]:
    """:func:`prepare_station`, then a running session row; returns (session, patient) ids."""
    from myoreach.live.recorder import create_session
    from myoreach.live.virtual_model import VIRTUAL_PATIENT_CODE
    from myoreach.storage import make_engine, make_session_factory

    patient_id = prepare_station(req.data_dir, req.database_url, say)
    engine = make_engine(req.database_url)
    try:
        factory = make_session_factory(engine)
        session_id = create_session(factory, VIRTUAL_PATIENT_CODE, req.mode, req.path)
    finally:
        engine.dispose()
    return session_id, patient_id


async def run_session(req: SessionRequest, say: Callable[[str], None]) -> dict[str, Any]:
    """Run the session; return the report (see ``myoreach session --help``)."""
    session_id, patient_id = await asyncio.to_thread(prepare, req, say)
    port = req.relay_port or free_port()
    token = req.token or secrets.token_urlsafe(16)
    env = {
        "MYOREACH_DATA_DIR": str(req.data_dir),
        "MYOREACH_DATABASE_URL": req.database_url,
        "MYOREACH_RELAY_PORT": str(port),
        "MYOREACH_STATION_TOKEN": token,
    }
    sup = Supervisor(req.data_dir / "logs" / f"session_{session_id:06d}", env)
    status = "interrupted"
    try:
        say("starting relay, robot, host, recorder, virtual patient")
        await sup.start("relay", ["relay"], ready_line="relay listening")
        await sup.start("robot", ["robot-process", "--mode", req.mode])
        await sup.start("host", ["host-process", "--patient-id", str(patient_id)])
        await sup.start("recorder", ["recorder-process", "--session-id", str(session_id)])
        await sup.start("sensor", ["virtual-patient", "--path", req.path, "--duration",
                                   str(req.duration), "--wait-for-trial"])  # fmt: skip
        try:
            url = f"ws://127.0.0.1:{port}"
            report, status = await _drive(req, (session_id, patient_id), sup, url, token, say)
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
        await asyncio.to_thread(_finish, req.database_url, session_id, status)
    report.update(await asyncio.to_thread(_db_counts, req.database_url, session_id))
    report["status"] = status
    report["emg_samples_expected"] = round(req.duration * EMG_FS)
    return report


async def _drive(
    req: SessionRequest,
    ids: tuple[int, int],
    sup: Supervisor,
    url: str,
    token: str,
    say: Callable[[str], None],
) -> tuple[dict[str, Any], str]:
    session_id, patient_id = ids
    topics = ["presence", "relay.stats", "trial.result", "session.event", "intent"]
    # the runner is not safety-critical: a lenient timeout keeps its view through load spikes
    peer = Peer(url, "api", token, name="session-runner", subscribe=topics, timeout_s=2.0)
    seen = _Seen()
    async with asyncio.TaskGroup() as tg:
        link = tg.create_task(peer.run())
        collector = tg.create_task(seen.collect(peer))
        try:
            await peer.wait_connected(10)
            say("waiting for the station's processes")
            async with asyncio.timeout(120):
                while not all(peer.alive(r) for r in STATION_ROLES):
                    if sup.died():
                        child = sup.died()[0]
                        raise SessionError(
                            f"{child.name} exited during start-up: {child.last_line()}"
                            f" (log: {child.log_path})"
                        )
                    await asyncio.sleep(0.05)
            info = {"mode": req.mode, "path": req.path, "patient_id": patient_id}
            peer.publish(p.SessionEvent(session_id=session_id, kind="session_start",
                                        detail=json.dumps(info)))  # fmt: skip
            await _host_ready(seen, session_id, sup, say)
            say(f"trial: {req.path}, {req.mode}, {req.duration:g} s")
            seen.started = True
            peer.publish(p.SessionEvent(session_id=session_id, kind="trial_start",
                                        detail=f"0:{req.path}"))  # fmt: skip
            watch = asyncio.ensure_future(sup.watch())
            done, _ = await asyncio.wait({watch}, timeout=req.duration)
            # the sensor may lag behind the wall clock under load; wait for its last sample
            # even when another child died (what it streams is still recorded)
            with _ignore_timeout():
                async with asyncio.timeout(15):
                    while seen.emg_done is None and peer.alive("sensor"):
                        await asyncio.sleep(0.05)
            await asyncio.sleep(0.3)  # the last windows reach the robot
            interrupted = bool(done) or watch.done()
            if not interrupted:
                watch.cancel()
            peer.publish(p.SessionEvent(session_id=session_id, kind="trial_end",
                                        detail=f"0:{req.path}"))  # fmt: skip
            with _ignore_timeout():
                async with asyncio.timeout(15):
                    while seen.result is None and peer.alive("recorder"):
                        await asyncio.sleep(0.05)
            peer.publish(p.SessionEvent(session_id=session_id, kind="session_end"))
            with _ignore_timeout():
                async with asyncio.timeout(20):  # the host answers after its EMG backlog
                    while any(
                        peer.alive(role) and f"{role}_stats" not in seen.stats
                        for role in ("host", "robot")
                    ):
                        await asyncio.sleep(0.05)
            # the recorder may lag behind (backpressure after a crash): let it catch up
            with _ignore_timeout():
                async with asyncio.timeout(15):
                    while seen.emg_done is not None and peer.alive("recorder"):
                        counts = await asyncio.to_thread(_db_counts, req.database_url, session_id)
                        if counts["emg_samples_recorded"] >= seen.emg_done:
                            break
                        await asyncio.sleep(0.2)
            await asyncio.sleep(1.1)  # one more relay stats period
        finally:
            collector.cancel()
            link.cancel()
    # a peer that lost its link and came back (heartbeat timeout under load) is not a crash
    lost = sorted({r for r in seen.lost if not peer.alive(r)} | {c.name for c in sup.died()})
    status = "interrupted" if (interrupted or lost) else "completed"
    return seen.report(lost), status


async def _host_ready(
    seen: _Seen, session_id: int, sup: Supervisor, say: Callable[[str], None]
) -> None:
    """Wait for the host's ``ready`` status of the session.

    Raises:
        SessionError: the host reports an error, dies, or is not ready in time.
    """
    say("waiting for the host to load the patient's models")
    try:
        async with asyncio.timeout(HOST_READY_TIMEOUT_S):
            while True:
                status = seen.host_status.get(session_id)
                if status is not None and status.state == "error":
                    raise SessionError(f"host: {status.message}")
                if status is not None and status.state == "ready":
                    return
                if sup.died():
                    child = sup.died()[0]
                    raise SessionError(f"{child.name} exited: {child.last_line()}")
                await asyncio.sleep(0.02)
    except TimeoutError as exc:
        raise SessionError(
            f"the host did not load the patient's models in {HOST_READY_TIMEOUT_S:g} s"
        ) from exc


class _ignore_timeout:  # noqa: N801
    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: object, *rest: object) -> bool:
        return kind is TimeoutError


class _Seen:
    """What the runner's peer saw during the session."""

    def __init__(self) -> None:
        self.result: p.TrialResult | None = None
        self.stats: dict[str, dict[str, Any]] = {}
        self.relay: p.RelayStats | None = None
        self.intents = 0
        self.stage_ms: dict[str, list[float]] = {}
        self.lost: list[str] = []
        self.emg_done: int | None = None
        self.reconnects = 0
        self.started = False
        self.host_status: dict[int, HostStatus] = {}

    async def collect(self, peer: Peer) -> None:
        from myoreach.live.host_service import STAGES

        while True:
            m = await peer.recv()
            if isinstance(m, p.TrialResult):
                self.result = m
            elif isinstance(m, p.RelayStats):
                self.relay = m
            elif isinstance(m, p.SessionEvent) and m.kind == HOST_STATUS_KIND:
                status = decode_status(m.detail)
                if status is not None:
                    self.host_status[m.session_id] = status
            elif isinstance(m, p.SessionEvent) and m.kind == "emg_done":
                self.emg_done = int(m.detail)
            elif isinstance(m, p.SessionEvent) and m.kind.endswith("_stats"):
                self.stats[m.kind] = json.loads(m.detail)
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
                if self.started:
                    self.lost.append(m.role)
                self.reconnects += 1

    def report(self, lost: list[str]) -> dict[str, Any]:
        host = self.stats.get("host_stats", {})
        robot = self.stats.get("robot_stats", {})
        lat = robot.get("latency_ms", {})
        return {
            "metrics": dict(self.result.metrics) if self.result else None,
            "intents_sent": host.get("intents"),
            "intents_received_by_runner": self.intents,
            "intents_applied": robot.get("intents_applied"),
            "frames_rejected": self.relay.frames_rejected if self.relay else None,
            "frames_dropped": self.relay.frames_dropped if self.relay else None,
            "latency_ms": {"p50": lat.get("p50"), "p99": lat.get("p99"),
                           "from": "sensor sends EMG chunk -> robot applies intent"},
            "stage_latency_ms": {
                k: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99))}
                for k, v in self.stage_ms.items()
            },
            "host": host,
            "robot": {k: v for k, v in robot.items() if k != "latency_ms"},
            "lost_processes": lost,
            "peer_link_losses": self.reconnects,
        }  # fmt: skip


def _finish(url: str, session_id: int, status: str) -> None:
    from myoreach.live.recorder import finish_session
    from myoreach.storage import make_engine, make_session_factory

    engine = make_engine(url)
    try:
        finish_session(make_session_factory(engine), session_id, status)
    finally:
        engine.dispose()


def _db_counts(url: str, session_id: int) -> dict[str, Any]:
    from myoreach.storage import EmgChunk, IntentRow, RobotSample, make_engine

    engine = make_engine(url)
    try:
        with engine.connect() as c:
            emg = c.scalar(
                select(func.coalesce(func.sum(EmgChunk.n_samples), 0)).where(
                    EmgChunk.session_id == session_id
                )
            )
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
    return {
        "session_id": session_id,
        "emg_samples_recorded": int(emg or 0),
        "robot_samples_recorded": int(robot or 0),
        "intents_recorded": int(intents or 0),
    }
