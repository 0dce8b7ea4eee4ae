"""Per-session patient models on the host: region fallback, sessions alternating between
patients through a real relay and a real host process, a model registered while the host
runs, a patient without a model (error status, no intents), and the dashboard's view."""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from datetime import date
from pathlib import Path

import msgspec
import numpy as np
import pytest
from pydantic import SecretStr
from sqlalchemy import Engine

from myoreach import protocol as p
from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.live.host_pipeline import HostConfig
from myoreach.live.patient_models import PatientPipelines, stream_of
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.settings import LiveSettings
from myoreach.live.virtual_model import load_patient_models
from myoreach.services.consents import ConsentFields
from myoreach.signal import PreprocessConfig, preprocess, sliding_windows
from myoreach.storage import Patient, make_engine, make_session_factory, upgrade_database
from myoreach_models.registry import ModelRegistry, RegionModels, RegistryError
from myoreach_models.stream_spec import StreamSpec

from .conftest import TOKEN
from .synthetic import cue_recording

CONSENT = ConsentFields(date(2026, 1, 5))  # the patients' treatment consent

#: Label maps of the test models: cue k (channel k-1 loud) → class.
IDENTITY: dict[int, int] = {}
MIRROR = {k: 9 - k for k in range(1, 9)}  # 1 → 8, 2 → 7, ...
SHIFT2 = {k: (k + 1) % 8 + 1 for k in range(1, 9)}  # 1 → 3, 2 → 4, ...
CHUNK = 50
N_STREAM = 1000  # samples streamed per session
N_INTENTS = (N_STREAM - 450) // 50 + 1


@functools.cache
def lda(label_map: tuple[tuple[int, int], ...]):  # type: ignore[no-untyped-def]
    """LDA (HTD features, filtered signal) trained on the cue recording with its labels
    mapped; its stream spec is the live host's (11 channels, 2 kHz, 450-sample windows)."""
    from myoreach_models.factory import make_classifier

    m = dict(label_map)
    rec = cue_recording(18, seed=1)
    w = sliding_windows(preprocess(rec.emg, PreprocessConfig()).filtered, 450, 50)
    ends = np.arange(449, rec.n_samples, 50)[: w.shape[0]]
    y = np.array([m.get(int(k), int(k)) for k in rec.label[ends]], dtype=np.int64)
    clf = make_classifier("lda-htd")
    clf.fit(w.astype(np.float32), y)
    assert clf.classes_ is not None
    stream = stream_of(HostConfig())
    clf.spec = StreamSpec(
        channel_names=CHANNEL_NAMES, fs=EMG_FS, window=450, increment=50,
        classes=tuple(int(c) for c in clf.classes_), preprocessing=stream["preprocessing"],
    )  # fmt: skip
    return clf


def model(label_map: dict[int, int]):  # type: ignore[no-untyped-def]
    return lda(tuple(sorted(label_map.items())))


def steady_emg(n: int, seed: int = 5) -> np.ndarray:
    """``(n, 11)`` [V]: the cue-1 pattern held (channel 0 loud)."""
    rng = np.random.default_rng(seed)
    emg = rng.normal(0.0, 2e-5, (n, 11))
    emg[:, 0] += rng.normal(0.0, 3e-4, n)
    emg[:, 2] += rng.normal(0.0, 1.5e-4, n)
    return emg.astype(np.float32)


def new_patients(engine: Engine, *codes: str) -> list[int]:
    with make_session_factory(engine).begin() as db:
        rows = [Patient(code=c) for c in codes]
        db.add_all(rows)
        db.flush()
        return [int(r.id) for r in rows]


@pytest.fixture
def db(tmp_path: Path) -> Iterator[tuple[str, Engine, ModelRegistry]]:
    url = f"sqlite:///{tmp_path / 'station.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    yield url, engine, ModelRegistry(engine, tmp_path / "models")
    engine.dispose()


# ---------------------------------------------------------------- region fallback


def test_region_fallback_order(db, caplog) -> None:
    _, engine, registry = db
    only_l, only_m, l_and_r, l_and_all, only_r, none = new_patients(
        engine, "P-L", "P-M", "P-LR", "P-LA", "P-R", "P-0"
    )
    clf = model(IDENTITY)
    l1 = registry.register(clf, patient_id=only_l, region="L")
    m2 = registry.register(clf, patient_id=only_m, region="M")
    l3 = registry.register(clf, patient_id=l_and_r, region="L")
    r3 = registry.register(clf, patient_id=l_and_r, region="R")
    l4 = registry.register(clf, patient_id=l_and_all, region="L")
    a4 = registry.register(clf, patient_id=l_and_all)
    r5 = registry.register(clf, patient_id=only_r, region="R")

    def picked(pid: int) -> dict[str, tuple[int, str]]:
        return {r: (c.model_id, c.source) for r, c in registry.resolve_regions(pid).items()}

    # L alone: M borrows its neighbour L, R its far neighbour L
    assert picked(only_l) == {"L": (l1, "region"), "M": (l1, "nearest"), "R": (l1, "nearest")}
    assert picked(only_m) == {"L": (m2, "nearest"), "M": (m2, "region"), "R": (m2, "nearest")}
    # M is next to both L and R: L first
    assert picked(l_and_r) == {"L": (l3, "region"), "M": (l3, "nearest"), "R": (r3, "region")}
    # the all-region model comes before a neighbour's
    assert picked(l_and_all) == {
        "L": (l4, "region"), "M": (a4, "all-region"), "R": (a4, "all-region"),
    }  # fmt: skip
    assert picked(only_r) == {"L": (r5, "nearest"), "M": (r5, "nearest"), "R": (r5, "region")}
    # an inactive model does not count: a newer L model replaces l1 as the active one
    l1b = registry.register(clf, patient_id=only_l, region="L")
    assert picked(only_l)["M"] == (l1b, "nearest")
    with pytest.raises(RegistryError, match=f"no active model for patient {none} in any region"):
        registry.resolve_regions(none)
    with pytest.raises(RegistryError, match="calibration wizard"):
        load_patient_models(engine, registry.artifact_dir, none, HostConfig())

    # the host's loader and RegionModels serve a region from its neighbour, with a log note
    caplog.set_level(logging.WARNING, logger="myoreach.live.patient_models")
    loaded = load_patient_models(engine, registry.artifact_dir, only_m, HostConfig())
    assert loaded["L"] is loaded["M"] is loaded["R"]  # one model, loaded once
    notes = [r.getMessage() for r in caplog.records]
    assert any("region L: no own or all-region model" in n and "region M" in n for n in notes)
    assert RegionModels(registry, l_and_r).for_cursor((0.0, -0.525)).id == l3


def test_pipelines_are_cached_by_model_ids(db) -> None:
    _, engine, registry = db
    (pid,) = new_patients(engine, "P-CACHE")
    first = registry.register(model(IDENTITY), patient_id=pid)
    pipelines = PatientPipelines(engine, registry.artifact_dir, HostConfig())
    a = pipelines.prepare(pid)
    b = pipelines.prepare(pid)
    assert not a.reused and b.reused and pipelines.loads == 1
    assert a.pipeline is not b.pipeline  # each session starts with fresh filter state
    assert b.models is a.models and a.models.model_ids == dict.fromkeys("LMR", first)
    newer = registry.register(model(MIRROR), patient_id=pid)  # the wizard activates a model
    c = pipelines.prepare(pid)
    assert not c.reused and pipelines.loads == 2
    assert c.models.model_ids == dict.fromkeys("LMR", newer)
    out = []
    x = steady_emg(600)
    for s in range(0, 600, CHUNK):
        out += c.pipeline.process(x[s : s + CHUNK], 0.0)
    assert {d.cls for d in out} == {8}  # the new model decides


def test_a_new_calibration_reloads_only_models_that_use_it(db) -> None:
    """Raw-window models ignore the MVC calibration: a new one reuses the loaded set; a cache
    miss reads each model's registry row once (resolve + load), not twice."""
    from sqlalchemy import event

    from myoreach.storage import Calibration

    _, engine, registry = db
    (pid,) = new_patients(engine, "P-RAW")
    registry.register(model(IDENTITY), patient_id=pid)
    pipelines = PatientPipelines(engine, registry.artifact_dir, HostConfig())
    statements: list[str] = []
    event.listen(engine, "before_cursor_execute",
                 lambda *a: statements.append(a[2]))  # fmt: skip
    first = pipelines.prepare(pid)
    model_reads = [q for q in statements if "FROM classifier_models" in q]
    assert not first.reused and first.models.calibration_id is None
    assert len(model_reads) == 2  # resolve_regions' active rows, then load()'s one row
    with make_session_factory(engine).begin() as s:
        s.add(Calibration(patient_id=pid, mvc=[2e-4] * 11, channel_names=list(CHANNEL_NAMES),
                          fs=EMG_FS))  # fmt: skip
    again = pipelines.prepare(pid)
    assert again.reused and pipelines.loads == 1 and again.models.calibration_id is None
    assert all(c.mvc_normalised is False for c in again.models.choices.values())


# ---------------------------------------------------------------- the real host process


class Collector:
    """Everything a lossless peer saw, with helpers to wait for it."""

    def __init__(self, peer: Peer) -> None:
        self.peer = peer
        self.got: list[p.Message] = []

    async def run(self) -> None:
        while True:
            self.got.append(await self.peer.recv())

    def statuses(self, sid: int) -> list[p.HostStatus]:
        return [m for m in self.got if isinstance(m, p.HostStatus) and m.session_id == sid]

    def stats(self, sid: int) -> dict | None:
        for m in self.got:
            if isinstance(m, p.PeerStats) and m.role == "host" and m.session_id == sid:
                return dict(m.counters)
        return None

    async def until(self, cond, timeout: float = 30.0) -> None:  # type: ignore[no-untyped-def]
        async with asyncio.timeout(timeout):
            while not cond():
                await asyncio.sleep(0.01)


async def run_session(
    relay: Relay, sensor: Peer, seen: Collector, sid: int, patient_id: int | None
) -> tuple:
    """session_start → host status → the steady EMG → session_end → host stats; returns
    (final status, intents of the session, host counters, session_start → status [s]).
    The session messages come from the collector's peer (it plays the session service)."""
    mark = len(seen.got)
    t0 = time.monotonic()
    seen.peer.publish(p.SessionStart(session_id=sid, patient_id=patient_id))
    await seen.until(lambda: any(s.state != "loading" for s in seen.statuses(sid)))
    t_status = time.monotonic() - t0
    status = seen.statuses(sid)[-1]
    x = steady_emg(N_STREAM, seed=sid)
    n_before = relay.counters.frames_in
    for s in range(0, N_STREAM, CHUNK):
        chunk = p.EmgChunk.from_array(
            x[s : s + CHUNK], source="test", fs=EMG_FS, first_index=s, t_first=s / EMG_FS
        )
        sensor.publish(chunk)
    # the end goes after every chunk of the session (another link: wait for the relay)
    await seen.until(lambda: relay.counters.frames_in >= n_before + N_STREAM // CHUNK)
    seen.peer.publish(p.SessionEnd(session_id=sid, status="completed"))
    await seen.until(lambda: seen.stats(sid) is not None)  # after every chunk of the session
    intents = [m for m in seen.got[mark:] if isinstance(m, p.Intent)]
    stats = seen.stats(sid)
    assert stats is not None
    return status, intents, stats, t_status


@pytest.mark.slow
def test_sessions_alternate_between_patients_on_a_real_host(db, tmp_path, live_settings):
    url, engine, registry = db
    pa, pb, pc = new_patients(engine, "P-A", "P-B", "P-C")
    a1 = registry.register(model(IDENTITY), patient_id=pa)  # all-region: cue 1 → class 1
    b1 = registry.register(model(MIRROR), patient_id=pb, region="M")  # M only: cue 1 → 8

    async def go() -> list[tuple]:
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            env = {
                **os.environ,
                "MYOREACH_DATA_DIR": str(tmp_path),
                "MYOREACH_DATABASE_URL": url,
                "MYOREACH_RELAY_PORT": str(relay.port),
                "MYOREACH_STATION_TOKEN": TOKEN,
            }
            host = subprocess.Popen(
                [sys.executable, "-m", "myoreach.live", "host-process", "--patient-id", str(pa)],
                env=env, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=1.0)
            topics = ["intent", "session.event", "presence"]
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=topics, timeout_s=1.0, lossless=True)
            seen = Collector(rec)
            tasks = [tg.create_task(x) for x in (sensor.run(), rec.run(), seen.run())]
            try:
                await sensor.wait_connected()
                await rec.wait_connected()
                await seen.until(lambda: rec.alive("host"), timeout=60)
                out = []
                out.append(await run_session(relay, sensor, seen, 1, pa))
                out.append(await run_session(relay, sensor, seen, 2, pb))
                out.append(await run_session(relay, sensor, seen, 3, pa))
                # the clinician retrains patient A while the host runs
                a2 = await asyncio.to_thread(registry.register, model(SHIFT2), patient_id=pa)
                out.append(await run_session(relay, sensor, seen, 4, pa))
                out.append(await run_session(relay, sensor, seen, 5, pc))
                out.append(await run_session(relay, sensor, seen, 6, None))  # names no patient
                out.append(await run_session(relay, sensor, seen, 7, pb))
                out.append(a2)
                loading = [seen.statuses(sid)[0].state for sid in range(1, 8)]
                out.append(loading)
                return out
            finally:
                for t in tasks:
                    t.cancel()
                host.terminate()
                _, err = host.communicate(timeout=20)
                assert host.returncode == 0, err

    *sessions, a2, first_states = asyncio.run(go())
    s1, s2, s3, s4, s5, s6, s7 = sessions
    print("session_start -> host status [ms]:", [round(s[3] * 1e3, 1) for s in sessions])
    # each session starts with "loading" (no intents until the models are in)
    assert first_states == ["loading"] * 5 + ["error", "loading"]

    def classes(s: tuple) -> set[int]:
        return {m.cls for m in s[1]}

    status, intents, *_ = s1
    assert status.state == "ready" and status.patient_id == pa
    assert status.models == dict.fromkeys("LMR", a1)
    assert len(intents) == N_INTENTS and classes(s1) == {1}
    status, intents, *_ = s2  # another patient: another person's classifier
    assert status.state == "ready" and status.models == dict.fromkeys("LMR", b1)
    assert any("nearest region M" in n for n in status.notes)
    assert len(intents) == N_INTENTS and classes(s2) == {8}
    assert s3[0].models == dict.fromkeys("LMR", a1) and classes(s3) == {1}
    # the model registered while the host ran serves the next session, without a restart
    assert s4[0].models == dict.fromkeys("LMR", a2) and classes(s4) == {3}
    assert len(s4[1]) == N_INTENTS
    # no model: an error the clinician can act on, and no intent at all
    status, intents, stats, _ = s5
    assert status.state == "error" and status.patient_id == pc
    assert f"no active model for patient {pc}" in status.message
    assert "calibration wizard" in status.message and "arm rests" in status.message
    assert intents == [] and stats["chunks_without_model"] == N_STREAM // CHUNK
    status, intents, *_ = s6
    assert status.state == "error" and "names no patient" in status.message and intents == []
    assert s7[0].models == dict.fromkeys("LMR", b1) and classes(s7) == {8}
    stats = s7[2]
    # preload(A) + B + A's new model read from artifacts; A, A, B again reused
    assert (stats["model_loads"], stats["model_reuses"], stats["model_errors"]) == (3, 3, 2)
    assert stats["chunks_refused"] == 0 and stats["intents_dropped"] == 0


# ---------------------------------------------------------------- the dashboard's view


class _HostStation:
    """A relay, an in-process HostService (per-session patient models), the station
    recorder (the session service), the robot and a (silent) sensor in a background event
    loop, as the dashboard's runner sees them over 127.0.0.1."""

    def __init__(self, settings: LiveSettings, patients: PatientPipelines, factory) -> None:
        self.url = ""
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(
            target=self._loop.run_until_complete,
            args=(self._main(settings, patients, factory),), daemon=True,
        )  # fmt: skip
        self._thread.start()
        assert self._ready.wait(30.0), "station did not start"

    async def _main(self, settings: LiveSettings, patients: PatientPipelines, factory) -> None:
        from myoreach.live.host_service import SUBSCRIPTIONS, HostService
        from myoreach.live.recorder import StationRecorder
        from myoreach.live.robot_service import SUBSCRIPTIONS as ROBOT_TOPICS
        from myoreach.live.robot_service import RobotService
        from myoreach_sim.station import RobotStation

        from .scripted import recorder_peer

        self._stop = asyncio.Event()
        async with Relay(settings).running() as relay:
            self.url = relay.url
            peer = Peer(relay.url, "host", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=2.0)
            self.service = HostService(peer, patients=patients)
            robot = Peer(relay.url, "robot", TOKEN, subscribe=ROBOT_TOPICS, timeout_s=2.0)
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=2.0)
            rp = recorder_peer(relay)
            station = await asyncio.to_thread(RobotStation)
            tasks = [asyncio.create_task(x) for x in (
                peer.run(), self.service.run(), robot.run(), sensor.run(), rp.run(),
                RobotService(robot, station).run(),
                StationRecorder(rp, factory, station_id="t").run(),
            )]  # fmt: skip
            for x in (peer, robot, sensor, rp):
                await x.wait_connected()
            self._ready.set()
            await self._stop.wait()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10.0)


def _until(cond, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "not seen in time"
        time.sleep(0.01)


def _content(status: tuple[int, p.HostStatus] | None) -> tuple[int, p.HostStatus] | None:
    """A (session, host status) pair without the message's sequence number and time."""
    if status is None:
        return None
    return status[0], msgspec.structs.replace(status[1], seq=0, t_mono=0.0)


def test_dashboard_runner_shows_the_host_status(db, live_settings) -> None:
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_dashboard.relay_station import RelayStation
    from myoreach_dashboard.runner import SessionPlan
    from myoreach_dashboard.session_panel import host_status_text
    from myoreach_dashboard.station_runner import StationSessionRunner

    _, engine, registry = db
    factory = make_session_factory(engine)
    records = PatientRecords(factory)
    trained = records.create_patient(PatientInput(code="P-TRAINED"), consent=CONSENT).id
    fresh = records.create_patient(PatientInput(code="P-FRESH"), consent=CONSENT).id
    only_r = registry.register(model(IDENTITY), patient_id=trained, region="R")
    patients = PatientPipelines(engine, registry.artifact_dir, HostConfig())
    settings = live_settings.model_copy(update={"station_token": SecretStr(TOKEN)})
    station = _HostStation(settings, patients, factory)
    view = RelayStation(station.url, TOKEN, timeout_s=2.0)
    try:
        view.wait_connected()
        runner = StationSessionRunner(view, records)
        _until(lambda: not runner.station_problem())
        assert host_status_text(runner) == ""  # no session yet
        sid = runner.start(SessionPlan(fresh, None, "open-loop", "circle", source="manual"))
        _until(lambda: runner.host_status() is not None and runner.host_status().state == "error")
        text = host_status_text(runner)
        assert text.startswith("**Classifier not running:") and "calibration wizard" in text
        assert f"no active model for patient {fresh}" in text and f"session {sid}" in text
        assert station.service.pipeline is None  # no intents for this session
        # the station's session service ends a session whose classifier cannot run
        _until(lambda: runner.tick(1 / 60) is not None and runner.status == "finished")
        assert "classifier cannot run" in runner.end_reason

        sid2 = runner.start(SessionPlan(trained, None, "open-loop", "circle", source="manual"))
        assert runner.host_status() is None or runner.host_status().state != "error"
        _until(lambda: runner.host_status() is not None and runner.host_status().state == "ready")
        text = host_status_text(runner)
        assert f"patient {trained}'s models: L {only_r}, M {only_r}, R {only_r}" in text
        assert "nearest region R" in text  # L and M borrow R's model: the clinician sees it
        assert view.host_status()[0] == sid2 and station.service.patient_id == trained
        # a dashboard that joins (or reconnects) during the session is told the status too
        with RelayStation(station.url, TOKEN, timeout_s=2.0) as late:
            late.wait_connected()
            _until(lambda: late.host_status() is not None)
            # the same status (the host may have said it again since: another seq and time)
            assert _content(late.host_status()) == _content(view.host_status())
        runner.tick(1 / 60)
        runner.stop()
        _until(lambda: runner.tick(1 / 60) is not None and runner.status == "finished")
    finally:
        view.close()
        station.close()


def test_host_main_without_preload_rests_until_a_session(db, tmp_path, live_settings) -> None:
    """``host_main(settings, None)`` (no ``--patient-id``): no intent before a session names
    its patient; then that patient's model decides."""
    from myoreach.live.processes import host_main

    url, engine, registry = db
    (pid,) = new_patients(engine, "P-LATE")
    mid = registry.register(model(MIRROR), patient_id=pid, region="L")

    async def go() -> tuple:
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            settings = live_settings.model_copy(
                update={"relay_port": relay.port, "database_url": url, "data_dir": tmp_path}
            )
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=1.0)
            topics = ["intent", "session.event", "presence"]
            rec = Peer(relay.url, "recorder", TOKEN, subscribe=topics, timeout_s=1.0, lossless=True)
            seen = Collector(rec)
            tasks = [tg.create_task(x) for x in (sensor.run(), rec.run(), seen.run())]
            tasks.append(tg.create_task(host_main(settings, None)))
            try:
                await rec.wait_connected()
                await seen.until(lambda: rec.alive("host"), timeout=30)
                x = steady_emg(N_STREAM)
                for s in range(0, N_STREAM, CHUNK):  # before any session: nothing to classify
                    sensor.publish(p.EmgChunk.from_array(
                        x[s : s + CHUNK], source="t", fs=EMG_FS, first_index=s, t_first=0.0
                    ))  # fmt: skip
                await seen.until(lambda: relay.counters.frames_in >= N_STREAM // CHUNK)
                rec.publish(p.SessionEnd(session_id=0, status="completed"))
                await seen.until(lambda: seen.stats(0) is not None)
                before = [m for m in seen.got if isinstance(m, p.Intent)]
                session = await run_session(relay, sensor, seen, 1, pid)
                return before, seen.stats(0), session
            finally:
                for t in tasks:
                    t.cancel()

    before, idle_stats, (status, intents, stats, _) = asyncio.run(go())
    assert before == [] and idle_stats["chunks_without_model"] == N_STREAM // CHUNK
    assert status.state == "ready" and status.models == dict.fromkeys("LMR", mid)
    assert len(intents) == N_INTENTS and {m.cls for m in intents} == {8}
    assert stats["model_loads"] == 1 and stats["model_reuses"] == 0


def test_switch_bench_times_new_and_reused_sets() -> None:
    from myoreach.live.patient_models_bench import run_switch

    r = run_switch("lda-htd", patients=3, rounds=2)
    # round 1 loads every set (the first one, which pays the imports, is left out), round 2
    # reuses all of them
    assert len(r.new_set_s) == 2 and len(r.reused_s) == 3
    assert all(t > 0 for t in r.new_set_s + r.reused_s) and r.ratio > 0
