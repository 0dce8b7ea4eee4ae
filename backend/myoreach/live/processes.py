"""The station's processes: one coroutine per role, each run by ``python -m myoreach.live``.

Every process builds its :class:`~myoreach.live.settings.LiveSettings` once, connects one
:class:`~myoreach.live.peer.Peer` and runs its service in a task group until cancelled
(SIGTERM and SIGINT cancel it, so the recorder writes its last batch).
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
import time
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.settings import LiveSettings

#: Silence timeout the recorder asks the relay for [s] (it is not safety-critical).
RECORDER_TIMEOUT_S = 5.0


def run_until_signal(main: Coroutine[Any, Any, None]) -> None:
    """Run ``main``; SIGTERM / SIGINT cancel it (clean shutdown, exit code 0)."""

    async def wrapper() -> None:
        task = asyncio.current_task()
        loop = asyncio.get_running_loop()
        assert task is not None
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, task.cancel)
        await main

    with contextlib.suppress(asyncio.CancelledError, KeyboardInterrupt):
        asyncio.run(wrapper())


#: The line a station process prints once it is on the relay (the supervisor waits for it).
READY_LINE = "on the relay"


async def say_ready(peer: Peer) -> None:
    """Print :data:`READY_LINE` once ``peer`` is connected (the supervisor's readiness)."""
    await peer.wait_connected(timeout=3600.0)
    print(f"{peer.role} {READY_LINE}", flush=True)


def realtime_priority(settings: LiveSettings) -> None:
    """A time-critical process asks for its CPU priority and logs what it got (on stderr,
    the process's log: stdout carries the ready lines others wait for)."""
    from myoreach.live.priority import set_nice

    print(set_nice(settings.realtime_nice), file=sys.stderr, flush=True)


def make_peer(settings: LiveSettings, role: p.Role, topics: tuple[str, ...], **kw: Any) -> Peer:
    """A peer of ``role`` for the relay of ``settings``."""
    return Peer(
        settings.relay_url,
        role,
        settings.station_token.get_secret_value(),
        subscribe=topics,
        heartbeat_s=settings.heartbeat_s,
        timeout_s=settings.heartbeat_timeout_s,
        **kw,
    )


async def robot_main(settings: LiveSettings, mode: str) -> None:
    """The robot: MuJoCo UR5 station + controller behind the relay."""
    from myoreach.live.robot_service import SUBSCRIPTIONS, RobotService
    from myoreach_sim.controller import Mode
    from myoreach_sim.station import RobotStation, StationConfig

    realtime_priority(settings)
    station = await asyncio.to_thread(RobotStation, StationConfig(mode=Mode(mode)))
    peer = make_peer(settings, "robot", SUBSCRIPTIONS, name="ur5-sim")
    service = RobotService(peer, station)
    async with asyncio.TaskGroup() as tg:
        tg.create_task(peer.run())
        tg.create_task(say_ready(peer))
        tg.create_task(service.run())


async def host_main(settings: LiveSettings, patient_id: int | None = None) -> None:
    """The host: each session's patient's registered models on the EMG stream.

    Every ``session_start`` loads (or reuses) the models of the patient it names (see
    :class:`~myoreach.live.host_service.HostService`). ``patient_id`` preloads that patient's
    models before the host joins the relay (their first prediction warms the lazy imports)
    and serves chunks that come before any ``session_start``.

    Raises:
        myoreach_models.registry.RegistryError: ``patient_id`` has no active model.
        myoreach_models.stream_spec.StreamMismatchError: one of its models does not fit.
    """
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.host_service import SUBSCRIPTIONS, HostService
    from myoreach.live.patient_models import PatientPipelines
    from myoreach.storage import make_engine

    realtime_priority(settings)
    config = HostConfig(preprocess=_preprocess_config(settings))
    engine = make_engine(settings.database_url)
    patients = PatientPipelines(engine, settings.data_dir / "models", config)
    preload = None
    if patient_id is not None:
        preload = await asyncio.to_thread(patients.prepare, patient_id)
    name = "host" if patient_id is None else f"host-patient-{patient_id}"
    peer = make_peer(settings, "host", SUBSCRIPTIONS, name=name)
    service = HostService(peer, patients=patients)
    if preload is not None and patient_id is not None:
        service.install(preload, patient_id)
    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(peer.run())
            tg.create_task(say_ready(peer))
            tg.create_task(service.run())
    finally:
        engine.dispose()


def _preprocess_config(settings: LiveSettings) -> Any:
    from myoreach.signal import PreprocessConfig

    return PreprocessConfig(notch_hz=settings.mains_hz)


async def virtual_sensor_main(
    settings: LiveSettings,
    path: str,
    duration: float | None,
    wait_for_trial: bool,
) -> None:
    """The virtual patient's EMG, reacting to the robot state, streamed to the relay.

    The patient follows each pass: at a ``trial_start`` it takes the pass's path and starts
    following it once the robot reports the pass (the handle is at the start); at the pass's
    end, the session's stop or end it rests. Without ``wait_for_trial`` it streams at once
    and follows ``path`` from the start; with it, it starts streaming at the first
    ``trial_start`` (or the first ``manual_input``). With ``duration`` [s] it stops after
    that long and publishes an ``emg_done`` with the number of samples sent. A
    ``manual_input`` message (a person steering from the dashboard) overrides the patient's
    behaviour until one with ``enabled=False`` arrives.
    """
    from myoreach.live.sensor import stream_source
    from myoreach.live.virtual_source import VirtualPatientSource, load_or_build_grid
    from myoreach.patient.manual_input import ManualInput, PatientInputError
    from myoreach.patient.virtual_patient import VirtualPatient
    from myoreach.tasks import get_path

    realtime_priority(settings)
    grid = await asyncio.to_thread(load_or_build_grid, grid_cache(settings))
    manual = ManualInput(enabled=False)
    patient = VirtualPatient(
        seed=settings.virtual_seed,
        path=None if wait_for_trial else get_path(path),
        grid=grid,
        mains_hz=settings.mains_hz,
        manual=manual,
    )
    source = VirtualPatientSource(patient, duration=duration)
    peer = make_peer(settings, "sensor", SENSOR_SUBSCRIPTIONS, name="virtual")
    started = asyncio.Event()
    session_id = -1
    #: monotonic time of the patient's time 0 (the stream's start), and each session's start
    stream_t0: float | None = None
    session_t0: dict[int, float] = {}
    #: the pass the patient waits to start following: (index, path name)
    waiting: tuple[int, str] | None = None
    if not wait_for_trial:
        started.set()

    async def follow() -> None:
        nonlocal session_id, waiting
        while True:
            msg = await peer.recv()
            if isinstance(msg, p.RobotState):
                source.set_robot_state((msg.x, msg.y), (msg.vx, msg.vy), msg.t_sim)
                if waiting is not None and msg.trial == waiting[0]:
                    patient.set_path(get_path(waiting[1]))
                    waiting = None
            elif isinstance(msg, p.SessionStart):
                session_t0.clear()  # only the running session's is kept
                session_t0[msg.session_id] = msg.t_mono
            elif isinstance(msg, p.TrialStart):
                session_id = msg.session_id
                try:
                    get_path(msg.path)
                except ValueError as exc:
                    peer.publish(p.CommandRefused(session_id=session_id, command="trial_start",
                                                  reason=str(exc)[:2000]))  # fmt: skip
                    continue
                patient.rest()
                waiting = (msg.index, msg.path)
                started.set()
            elif isinstance(msg, p.TrialEnd | p.SessionStop | p.SessionEnd):
                if msg.session_id == session_id:
                    patient.rest()
                    waiting = None
                if isinstance(msg, p.SessionEnd):  # what was sent, for the EMG's accounting
                    session_t0.pop(msg.session_id, None)
                    counters = {"samples_sent": source.samples_generated, "fs": source.fs}
                    peer.publish(p.PeerStats(session_id=msg.session_id, role="sensor",
                                             counters=counters))  # fmt: skip
            elif isinstance(msg, p.ManualInput):
                try:
                    apply_manual_input(manual, msg)
                except PatientInputError as exc:
                    peer.publish(p.CommandRefused(session_id=session_id, command="manual_input",
                                                  reason=str(exc)[:2000]))  # fmt: skip
                    continue
                started.set()

    told = 0  # the patient's intent changes published (or skipped outside a session)

    def tell_intents() -> None:
        """Publish the intent changes in the chunk just sent, during a session."""
        nonlocal told
        new = min(patient.n_intent_changes - told, len(patient.intent_changes))
        told = patient.n_intent_changes
        if new <= 0 or session_id not in session_t0 or stream_t0 is None:
            return
        t0 = session_t0[session_id]
        for t, cls in list(patient.intent_changes)[-new:]:
            t_session = stream_t0 + t - t0
            if t_session >= -60.0:  # the message's bound (a chunk is 25 ms: never reached)
                peer.publish(p.PatientIntent(session_id=session_id, cls=cls,
                                             t_session=t_session))  # fmt: skip

    async with asyncio.TaskGroup() as tg:
        tg.create_task(peer.run())
        tg.create_task(say_ready(peer))
        follower = tg.create_task(follow())
        await started.wait()
        stream_t0 = time.monotonic()  # the source's sample 0 is due now (paced from here)
        sent = await stream_source(source, peer, chunk_samples=50, realtime=True,
                                   on_sent=lambda _n: tell_intents())  # fmt: skip
        peer.publish(p.EmgDone(session_id=session_id, samples=sent))
        await peer.drain()
        follower.cancel()
        await asyncio.Future()  # stay connected until stopped


#: Topics of the virtual-patient sensor.
SENSOR_SUBSCRIPTIONS: tuple[str, ...] = ("robot.state", "session.event", "patient.manual")

#: Topics of the LSL sensor (it answers a session's start and end with its counters).
LSL_SENSOR_SUBSCRIPTIONS: tuple[str, ...] = ("session.event",)
#: Exit code of the LSL sensor when its stream is missing, unfit or lost.
LSL_SENSOR_EXIT = 3


async def lsl_sensor_main(
    settings: LiveSettings,
    stream: str,
    unit: str | None = None,
    resolve_timeout: float = 10.0,
) -> None:
    """An amplifier's LSL stream, streamed continuously to the relay (peer name ``lsl``).

    The stream is resolved and checked (:class:`~myoreach.live.lsl.LslSource`: 11 channels,
    2000 Hz, floating point, a voltage unit) before the process joins the relay; its samples
    are published in volts, as they come (LSL paces them). At every ``session_start`` and
    ``session_end`` it publishes its ``peer_stats``: ``source`` (``lsl``), ``stream``,
    ``source_id``, ``unit``, ``volts_per_unit`` [V], ``fs`` [Hz], ``samples_sent`` and
    ``chunks_refused`` (the recorder stores the start's with the session: which amplifier
    recorded it).

    Args:
        settings: the process's settings (relay, credential, LSL configuration).
        stream: LSL stream name.
        unit: the unit the operator states for a stream that declares none.
        resolve_timeout: how long to look for the stream [s].

    Raises:
        LslError: the stream was not found, or was lost (the outlet went away): the
            process exits non-zero and the supervisor restarts it.
        ChunkError: the stream does not fit the station.
    """
    from myoreach.live.lsl import LslError, LslSource, station_lsl_config, use_local_lsl
    from myoreach.live.sensor import stream_source

    realtime_priority(settings)
    use_local_lsl(station_lsl_config(settings))
    source = await asyncio.to_thread(LslSource, stream, resolve_timeout=resolve_timeout, unit=unit)
    check = source.check
    stated = " (stated with --emg-unit)" if check.unit_stated else ""
    print(f"LSL stream {stream!r} (source id {check.source_id!r} on {check.hostname}):"
          f" {check.n_channels} channels at {check.fs:g} Hz in {check.unit!r}{stated},"
          f" x{check.scale:g} to volts", file=sys.stderr, flush=True)  # fmt: skip
    peer = make_peer(settings, "sensor", LSL_SENSOR_SUBSCRIPTIONS, name="lsl")
    sent = 0
    refused = 0

    def count_sent(n: int) -> None:
        nonlocal sent
        sent += n

    def count_refused(exc: Exception) -> None:
        nonlocal refused
        refused += 1
        if refused <= 10 or refused % 1000 == 0:
            print(f"chunk {refused} refused: {exc}", file=sys.stderr, flush=True)

    def counters() -> dict[str, Any]:
        return {"source": source.name, "stream": stream, "source_id": check.source_id,
                "unit": check.unit, "unit_stated": check.unit_stated,
                "volts_per_unit": check.scale, "fs": source.fs, "samples_sent": sent,
                "chunks_refused": refused}  # fmt: skip

    async def answer() -> None:
        while True:
            msg = await peer.recv()
            if isinstance(msg, p.SessionStart | p.SessionEnd):
                peer.publish(p.PeerStats(session_id=msg.session_id, role="sensor",
                                         counters=counters()))  # fmt: skip

    async with asyncio.TaskGroup() as tg:
        tasks = [tg.create_task(peer.run()), tg.create_task(say_ready(peer)),
                 tg.create_task(answer())]  # fmt: skip
        await stream_source(source, peer, chunk_samples=50, realtime=True,
                            on_sent=count_sent, on_refused=count_refused)  # fmt: skip
        with contextlib.suppress(TimeoutError):  # the last chunks, if the relay takes them
            await peer.drain(timeout=2.0)
        for task in tasks:
            task.cancel()
    source.close()
    raise LslError(f"LSL stream {stream!r} lost after {sent} samples: the amplifier or its"
                   " outlet stopped (myoreach up restarts this sensor with back-off; it takes"
                   " the stream again once the outlet is back)")  # fmt: skip


def apply_manual_input(manual: Any, msg: p.ManualInput) -> None:
    """Apply a ``manual_input`` message to a :class:`myoreach.patient.ManualInput`.

    Raises:
        PatientInputError: direction not 0..8, effort outside [0, 1] or an unknown MVC
            muscle; nothing changes.
    """
    if msg.enabled:
        manual.set(msg.direction, msg.effort, msg.mvc_muscle)
        manual.enabled = True
    else:
        manual.release()
        manual.enabled = False


def grid_cache(settings: LiveSettings) -> Path:
    """Where the virtual patient's activation grid is cached (the dashboard's file too)."""
    from myoreach.patient import GRID_CACHE

    return settings.data_dir / GRID_CACHE


async def recorder_main(settings: LiveSettings) -> None:
    """The station recorder: runs and records every session the API or the dashboard starts
    (see :class:`~myoreach.live.recorder.StationRecorder`)."""
    from myoreach.live.recorder import SUBSCRIPTIONS, StationRecorder
    from myoreach.live.robot_service import STATION_RECORDER_NAME
    from myoreach.storage import make_engine, make_session_factory

    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    peer = make_peer(settings, "recorder", SUBSCRIPTIONS, name=STATION_RECORDER_NAME,
                     lossless=True)  # fmt: skip
    # not safety-critical, and it resumes from the relay's journal: ride out load spikes
    peer.timeout_s = max(peer.timeout_s, RECORDER_TIMEOUT_S)
    recorder = StationRecorder(peer, factory, station_id=settings.station_id)
    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(peer.run())
            tg.create_task(say_ready(peer))
            tg.create_task(recorder.run())
    finally:
        engine.dispose()
