"""The session runner in relay mode: a real relay on 127.0.0.1, the dashboard's
RelayStation and RelayLink, and scripted robot/sensor peers that see what the station's
processes would (session and trial events, manual input, e-stop)."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pydantic import SecretStr

from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.settings import LiveSettings
from myoreach.storage import TrainingSession, Trial
from myoreach_dashboard.records import PatientInput, PatientRecords
from myoreach_dashboard.relay_link import RelayLink, StationUnavailableError
from myoreach_dashboard.relay_station import RelayStation
from myoreach_dashboard.runner import RunnerError, SessionPlan, SessionRunner

TOKEN = "station-secret"
DT = 1.0 / 60.0


class _Station:
    """A relay plus a robot peer and a sensor peer, in a background event loop; every message
    they receive is kept in :attr:`got`."""

    def __init__(self, tmp: Path) -> None:
        self.got: list[p.Message] = []
        self.url = ""
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(
            target=self._loop.run_until_complete, args=(self._main(tmp),), daemon=True
        )
        self._thread.start()
        assert self._ready.wait(20.0), "relay did not start"

    async def _main(self, tmp: Path) -> None:
        self._stop = asyncio.Event()
        settings = LiveSettings(
            data_dir=tmp, relay_port=0, station_token=SecretStr(TOKEN), heartbeat_timeout_s=1.0
        )
        async with Relay(settings).running() as relay:
            self.url = relay.url
            self.robot = Peer(
                relay.url, "robot", TOKEN, subscribe=["session.event", "estop"], timeout_s=1.0
            )
            sensor = Peer(relay.url, "sensor", TOKEN, subscribe=["patient.manual"], timeout_s=1.0)
            tasks = [asyncio.create_task(x.run()) for x in (self.robot, sensor)]
            for x in (self.robot, sensor):
                await x.wait_connected()

            async def collect(peer: Peer) -> None:
                while True:
                    self.got.append(await peer.recv())

            tasks += [asyncio.create_task(collect(x)) for x in (self.robot, sensor)]
            self._ready.set()
            await self._stop.wait()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    def robot_state(self, x: float, y: float, t: float, **kw: object) -> None:
        msg = p.RobotState(x=x, y=y, t_sim=t, mode="open-loop", **kw)  # type: ignore[arg-type]
        self._loop.call_soon_threadsafe(self.robot.publish, msg)

    def events(self) -> list[tuple[str, str]]:
        return [(m.kind, m.detail) for m in self.got if isinstance(m, p.SessionEvent)]

    def wait_for(self, cond, timeout: float = 5.0) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f"not seen in time; got {self.events()}"
            time.sleep(0.01)

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10.0)


@pytest.fixture
def station(tmp_path: Path) -> Iterator[_Station]:
    s = _Station(tmp_path)
    yield s
    s.close()


@pytest.fixture
def relay_runner(station: _Station, session_factory) -> Iterator[SessionRunner]:
    view = RelayStation(station.url, TOKEN, effort=0.5, timeout_s=1.0)
    view.wait_connected()
    runner = SessionRunner(
        view,
        PatientRecords(session_factory),
        trial_timeout=30.0,
        relay=RelayLink(station.url, TOKEN),
    )
    yield runner
    view.close()


def test_session_events_manual_input_and_no_local_storage(
    station: _Station, relay_runner: SessionRunner, session_factory
) -> None:
    runner = relay_runner
    pid = runner.records.create_patient(PatientInput(code="P-RELAY")).id
    station.robot_state(0.1, -0.5, 5.0)  # the robot has been running for 5 s
    station.wait_for(lambda: runner.station.state().t == 5.0)
    sid = runner.start(SessionPlan(pid, None, "open-loop", "co-ptp", source="manual"))
    station.wait_for(lambda: ("trial_start", "0:co-ptp") in station.events())
    kinds = [k for k, _ in station.events()]
    assert kinds.index("reset") < kinds.index("session_start") < kinds.index("trial_start")
    start = next(d for k, d in station.events() if k == "session_start")
    assert json.loads(start) == {"mode": "open-loop", "path": "co-ptp", "patient_id": pid}
    assert all(
        m.session_id == sid for m in station.got if isinstance(m, p.SessionEvent)
    )  # the station's pause/reset events name the dashboard's session
    # the person holds "right": a manual_input for the station's virtual patient, no intent
    runner.set_manual_intent(3)
    runner.tick(DT)
    station.wait_for(lambda: any(isinstance(m, p.ManualInput) for m in station.got))
    manual = next(m for m in station.got if isinstance(m, p.ManualInput))
    assert (manual.direction, manual.effort, manual.enabled) == (3, 0.5, True)
    # the robot re-homed (its clock restarts); its states are what the runner tracks
    for i in range(1, 6):
        station.robot_state(0.01 * i, -0.525, 0.1 * i, intent_cls=3)
        want = 0.1 * i
        station.wait_for(lambda w=want: runner.station.state().t == pytest.approx(w))
        s = runner.tick(DT)
        runner.tick(DT)  # same robot state twice: recorded once
    assert s.intent == 3 and s.handle_xy[0] == pytest.approx(0.05)
    assert list(runner._t) == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])  # from the reset point
    runner.stop()
    station.wait_for(lambda: ("session_end", "stopped") in station.events())
    kinds = [k for k, _ in station.events()]
    assert kinds[-2:] == ["trial_end", "session_end"]
    # the station recorder stores trials and samples; the dashboard only closes its session
    with session_factory() as db:
        assert db.query(Trial).filter_by(session_id=sid).count() == 0
        assert db.get(TrainingSession, sid).status == "stopped"
    assert runner.results[0].status == "stopped" and not runner.relay_errors


def test_virtual_source_leaves_the_patient_its_behaviour_and_estop(
    station: _Station, relay_runner: SessionRunner
) -> None:
    runner = relay_runner
    pid = runner.records.create_patient(PatientInput(code="P-RELAY2")).id
    runner.start(SessionPlan(pid, None, "open-loop", "circle", source="virtual"))
    station.wait_for(lambda: ("trial_start", "0:circle") in station.events())
    releases = [m for m in station.got if isinstance(m, p.ManualInput)]
    assert [m.enabled for m in releases] == [False]  # released, never steered
    for _ in range(5):
        runner.tick(DT)
    assert [m.enabled for m in station.got if isinstance(m, p.ManualInput)] == [False]
    runner.emergency_stop()
    assert runner.station.state().safety == "emergency_stop"  # shown at once
    station.wait_for(lambda: ("session_end", "emergency_stop") in station.events())
    assert any(isinstance(m, p.Estop) for m in station.got)
    assert ("trial_end", "interrupted") in station.events()
    assert runner.status == "emergency_stop"


def test_unreachable_relay_refuses_the_start_and_closes_the_session(session_factory) -> None:
    from myoreach_dashboard.station import LocalStation

    from .conftest import free_port

    url = f"ws://127.0.0.1:{free_port()}/"
    runner = SessionRunner(
        LocalStation(), PatientRecords(session_factory), relay=RelayLink(url, TOKEN, 0.5)
    )
    pid = runner.records.create_patient(PatientInput(code="P-OFF")).id
    with pytest.raises(RunnerError, match="did not get the session"):
        runner.start(SessionPlan(pid, None, "open-loop", "circle"))
    assert runner.status == "idle"
    with session_factory() as db:
        assert [r.status for r in db.query(TrainingSession).filter_by(patient_id=pid)] == [
            "interrupted"
        ]
    with pytest.raises(StationUnavailableError, match="station token"):
        RelayLink.from_settings(LiveSettings(station_token=SecretStr("")))
