"""RelayStation: the dashboard's StationView over the live relay (real sockets, real robot)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pydantic import SecretStr

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.processes import apply_manual_input
from myoreach.live.relay import Relay
from myoreach.live.robot_service import SUBSCRIPTIONS, RobotService
from myoreach.live.session_runner import prepare_station
from myoreach.live.settings import LiveSettings
from myoreach.patient.manual_input import ManualInput, PatientInputError
from myoreach_dashboard.relay_station import RelayStation, RelayStationError

from .station_processes import station_processes

TOKEN = "station-secret"


def _settings(tmp: Path) -> LiveSettings:
    return LiveSettings(
        data_dir=tmp, relay_port=0, station_token=SecretStr(TOKEN), heartbeat_timeout_s=0.6
    )


def _until(cond, timeout: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.01)


async def _next(peer: Peer, kind: type, timeout: float = 5.0):  # type: ignore[no-untyped-def]
    async with asyncio.timeout(timeout):
        while not isinstance(m := await peer.recv(), kind):
            pass
    return m


def test_from_settings_needs_a_token(tmp_path):
    with pytest.raises(RelayStationError, match="station token"):
        RelayStation.from_settings(LiveSettings(data_dir=tmp_path, station_token=SecretStr("")))


def test_round_trip_state_and_commands(tmp_path):
    """Robot state, intent and EMG reach the view; manual input, pause, reset, e-stop leave it."""
    q = [0.1, -1.2, 1.3, -1.4, -1.5, 0.2]
    proba = [0.02] * 9
    proba[3] = 0.84
    emg = np.arange(50 * 11, dtype=np.float32).reshape(50, 11) * 1e-6

    async def go() -> dict[str, object]:
        out: dict[str, object] = {}
        async with Relay(_settings(tmp_path)).running() as relay, asyncio.TaskGroup() as tg:
            robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6)
            host = Peer(relay.url, "host", TOKEN, timeout_s=0.6)
            sensor = Peer(relay.url, "sensor", TOKEN, subscribe=["patient.manual"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (robot, host, sensor)]
            for x in (robot, host, sensor):
                await x.wait_connected()
            st = await asyncio.to_thread(RelayStation, relay.url, TOKEN, effort=0.5)
            try:
                await asyncio.to_thread(st.wait_connected)
                await asyncio.sleep(0.1)
                robot.publish(p.RobotState(x=0.05, y=-0.5, q=q, intent_cls=3, t_sim=1.25,
                                           mode="open-loop"))  # fmt: skip
                host.publish(p.Intent(cls=3, probabilities=proba, intensity=0.4))
                sensor.publish(p.EmgChunk.from_array(emg, source="t", fs=2000.0,
                                                     first_index=0, t_first=0.0))  # fmt: skip
                await asyncio.to_thread(
                    _until, lambda: st.state().t == 1.25 and st.state().emg.shape == (50, 11)
                )
                out["state"] = st.state()
                out["classified"] = st.classified
                st.set_manual(3, 0.4)
                out["manual"] = await _next(sensor, p.ManualInput)
                st.set_intent(7)  # the runner's intent: the default effort
                out["manual2"] = await _next(sensor, p.ManualInput)
                st.release_manual()
                out["release"] = await _next(sensor, p.ManualInput)
                st.pause(True)
                out["pause"] = await _next(robot, p.Pause)
                robot.publish(p.RobotState(x=0.05, y=-0.5, paused=True, t_sim=1.5,
                                           mode="open-loop"))  # fmt: skip
                await asyncio.to_thread(_until, lambda: st.state().t == 1.5)
                out["paused_view"] = st.state().safety
                st.pause(False)
                out["resume"] = await _next(robot, p.Resume)
                st.emergency_stop()
                out["estop_view"] = st.state().safety
                out["estop"] = await _next(robot, p.Estop)
                # the robot confirms, later is reset: the view follows it
                robot.publish(
                    p.RobotState(x=0.05, y=-0.5, estopped=True, t_sim=2.0, mode="open-loop")
                )
                await asyncio.to_thread(_until, lambda: st.state().t == 2.0)
                out["confirmed_view"] = st.state().safety
                robot.publish(
                    p.RobotState(x=0.05, y=-0.5, estopped=False, t_sim=3.0, mode="open-loop")
                )
                await asyncio.to_thread(_until, lambda: st.state().t == 3.0)
                out["rearmed_view"] = st.state().safety
                # a protective (force) stop holds the arm like the e-stop: shown as one
                robot.publish(p.RobotState(x=0.05, y=-0.5, protective_stop=True, t_sim=3.5,
                                           mode="open-loop"))  # fmt: skip
                await asyncio.to_thread(_until, lambda: st.state().t == 3.5)
                out["protective_view"] = st.state().safety
                st.emergency_stop()
                st.reset_estop()
                out["reset"] = await _next(robot, p.EstopReset)
                out["reset_view"] = st.state().safety
                st.move_to(np.array([0.1, -0.5]))
                out["move"] = await _next(robot, p.MoveTo)
                st.set_mode("closed-loop")  # the robot switches at the session_start
                st.set_mode("open-loop")
            finally:
                st.close()
            for t in links:
                t.cancel()
        return out

    out = asyncio.run(go())
    s = out["state"]
    np.testing.assert_allclose(s.handle_xy, [0.05, -0.5])
    np.testing.assert_allclose(s.q, q)
    assert s.intent == 3 and s.safety == "ok"
    np.testing.assert_allclose(s.probabilities, proba)
    np.testing.assert_array_equal(s.emg, emg)
    assert out["classified"] == 3
    m = out["manual"]
    assert (m.direction, m.effort, m.enabled) == (3, pytest.approx(0.4), True)
    m2 = out["manual2"]
    assert (m2.direction, m2.effort) == (7, pytest.approx(0.5))
    assert out["release"].enabled is False
    assert isinstance(out["pause"], p.Pause) and isinstance(out["resume"], p.Resume)
    assert out["paused_view"] == "paused"
    assert out["estop_view"] == "emergency_stop"  # shown before the robot confirms
    assert out["estop"].reason == "dashboard emergency stop"
    assert out["confirmed_view"] == "emergency_stop" and out["rearmed_view"] == "ok"
    assert isinstance(out["reset"], p.EstopReset)  # a reset moves nothing: no target in it
    assert (out["move"].x, out["move"].y) == (0.1, -0.5)  # a move is its own command
    assert out["protective_view"] == "emergency_stop"
    assert out["reset_view"] == "ok"  # the last robot state (a stop) predates the reset


def test_bad_commands_are_refused(tmp_path):
    st = RelayStation("ws://127.0.0.1:9", TOKEN)  # nothing listens: commands still validated
    try:
        with pytest.raises(ValueError, match="direction"):
            st.set_manual(9)
        with pytest.raises(ValueError, match="effort"):
            st.set_manual(1, 1.5)
        with pytest.raises(ValueError, match="workspace"):
            st.move_to(np.array([5.0, 0.0]))
        with pytest.raises(ValueError, match="mode"):
            st.set_mode("fast")
        with pytest.raises(ValueError, match="dt"):
            st.step(0.0)
        assert st.state().safety == "ok" and not st.connected
        with pytest.raises(RelayStationError, match="not reachable"):
            st.wait_connected(0.3)
    finally:
        st.close()
    with pytest.raises(RelayStationError, match="closed"):
        st.emergency_stop()


def test_refused_token_is_reported(tmp_path):
    async def go() -> str:
        async with Relay(_settings(tmp_path)).running() as relay:
            st = await asyncio.to_thread(RelayStation, relay.url, "wrong-token")
            try:
                with pytest.raises(RelayStationError, match="unauthenticated") as info:
                    await asyncio.to_thread(st.wait_connected, 5.0)
            finally:
                st.close()
            return str(info.value)

    assert "refused dashboard peer" in asyncio.run(go())


def test_manual_input_message_applies_to_the_patient():
    manual = ManualInput(enabled=False)
    apply_manual_input(manual, p.ManualInput(direction=5, effort=0.3))
    assert manual.enabled and manual.command.direction == 5 and manual.command.effort == 0.3
    with pytest.raises(PatientInputError):
        apply_manual_input(manual, p.ManualInput(direction=12, effort=0.3))
    assert manual.command.direction == 5  # unchanged
    apply_manual_input(manual, p.ManualInput(enabled=False))
    assert not manual.enabled and manual.command.direction == 0
    frame = p.encode(p.ManualInput(direction=2, effort=0.25))
    assert p.decode(frame) == p.ManualInput(direction=2, effort=0.25)


@pytest.mark.slow
def test_pause_estop_reset_and_move_on_the_real_robot(tmp_path):
    """In a pass, the robot process holds still while paused and follows again on resume;
    it latches the e-stop; the reset clears it without motion; a move is a motion of its
    own that ends where asked."""
    from myoreach.live.robot_service import STATION_RECORDER_NAME
    from myoreach_sim.kinematics import HandleKinematics
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go() -> dict[str, object]:
        out: dict[str, object] = {}
        async with Relay(_settings(tmp_path)).running() as relay, asyncio.TaskGroup() as tg:
            robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=1.0)
            host = Peer(relay.url, "host", TOKEN, timeout_s=1.0)
            conductor = Peer(relay.url, "recorder", TOKEN, name=STATION_RECORDER_NAME,
                             timeout_s=1.0)  # fmt: skip
            links = [tg.create_task(x.run()) for x in (robot, host, conductor)]
            for x in (robot, host, conductor):
                await x.wait_connected()
            serving = tg.create_task(RobotService(robot, station).run())
            st = await asyncio.to_thread(RelayStation, relay.url, TOKEN)
            try:
                await asyncio.to_thread(st.wait_connected)

                async def push(seconds: float) -> None:
                    for _ in range(round(seconds / 0.025)):
                        host.publish(p.Intent(cls=3, probabilities=[], intensity=0.6))
                        await asyncio.sleep(0.025)

                await asyncio.to_thread(_until, lambda: st.robot() is not None)
                here = st.state().handle_xy
                conductor.publish(p.SessionStart(session_id=1, patient_id=1))
                conductor.publish(p.TrialStart(session_id=1, index=0, path="circle",
                                               start_x=float(here[0]), start_y=float(here[1])))
                await asyncio.to_thread(_until, lambda: st.robot().trial == 0)
                st.session_id = 1
                out["start"] = st.state()
                st.pause(True)
                await asyncio.to_thread(_until, lambda: st.robot().paused)
                await push(0.6)
                out["paused"] = st.state()
                st.pause(False)
                await push(0.8)
                await asyncio.sleep(0.1)
                out["moved"] = st.state()
                st.emergency_stop()
                await asyncio.to_thread(_until, lambda: station.estopped)
                await push(0.5)
                await asyncio.sleep(0.2)
                out["stopped"] = st.state()
                st.reset_estop()
                await asyncio.to_thread(_until, lambda: not station.estopped)
                await asyncio.sleep(0.3)
                out["reset"] = st.state()
                st.move_to(np.array([-0.1, -0.5]))
                target = np.array([-0.1, -0.5])
                await asyncio.to_thread(_until, lambda: st.arrived(target), 15)
                out["home"] = st.state()
            finally:
                st.close()
            for t in [*links, serving]:
                t.cancel()
        return out

    out = asyncio.run(go())
    start, paused, moved, stopped, reset, home = (
        out[k] for k in ("start", "paused", "moved", "stopped", "reset", "home")
    )
    assert paused.safety == "paused"
    assert abs(paused.handle_xy[0] - start.handle_xy[0]) < 2e-3  # held still while paused
    assert moved.handle_xy[0] - start.handle_xy[0] > 0.01  # intent 3 = +x once resumed
    assert stopped.safety == "emergency_stop" and stopped.intent == 0
    assert reset.safety == "ok"
    np.testing.assert_allclose(reset.handle_xy, stopped.handle_xy, atol=1e-3)  # no motion
    assert reset.t > stopped.t  # the clock runs on: never restarted
    np.testing.assert_allclose(home.handle_xy, [-0.1, -0.5], atol=3e-3)
    # the joints the robot reports put the handle where it says it is
    position, _rotation = HandleKinematics().pose(home.q)
    np.testing.assert_allclose(position[:2], home.handle_xy, atol=3e-3)


# ---------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def station_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, int]:
    """Data dir with the virtual patient's grid and registered model (built once, ~15 s)."""
    d = tmp_path_factory.mktemp("relay_station")
    db = f"sqlite:///{d / 'myoreach.db'}"
    pid = prepare_station(d, db, lambda _m: None)
    return d, db, pid


@pytest.fixture
def live_station(station_dir: tuple[Path, str, int]) -> Iterator[str]:
    """Relay, robot, host, station recorder and virtual patient as real processes; yields
    the relay URL."""
    d, db, pid = station_dir
    with station_processes(
        d, db, TOKEN,
        [
            ["robot-process", "--mode", "open-loop"],
            ["host-process", "--patient-id", str(pid)],
            ["recorder-process"],
            ["virtual-patient", "--path", "circle", "--wait-for-trial"],
        ],
    ) as url:  # fmt: skip
        yield url


@pytest.mark.slow
def test_be_the_patient_end_to_end(live_station: str, station_dir: tuple[Path, str, int]):
    """A session with the manual source: the person's direction → the virtual patient's
    EMG → the host's classifier → the robot, in a pass: the handle moves the way the person
    steers."""
    from myoreach.storage import make_engine, make_session_factory
    from myoreach_dashboard.records import PatientRecords
    from myoreach_dashboard.runner import SessionPlan
    from myoreach_dashboard.station_runner import StationSessionRunner

    _, db, pid = station_dir
    engine = make_engine(db)
    records = PatientRecords(make_session_factory(engine))
    with RelayStation(live_station, TOKEN, effort=0.7) as st:
        st.wait_connected(10)
        runner = StationSessionRunner(st, records)
        _until(lambda: not runner.station_problem(), 60)
        sid = runner.start(SessionPlan(pid, None, "open-loop", "circle", source="manual"))
        _until(lambda: runner.tick(0.02) is not None and runner.trial_status == "running", 60)
        start = st.state()
        t0 = time.monotonic()
        runner.set_manual_intent(3)  # right: +x
        deadline = t0 + 20
        t_1cm = None
        while time.monotonic() < deadline and st.state().handle_xy[0] - start.handle_xy[0] < 0.03:
            if t_1cm is None and st.state().handle_xy[0] - start.handle_xy[0] >= 0.01:
                t_1cm = time.monotonic() - t0
            runner.tick(0.02)
            time.sleep(0.02)
        t_3cm = time.monotonic() - t0
        right = st.state()
        assert st.state().emg.shape[1] == 11  # the patient's EMG reaches the dashboard
        t1 = time.monotonic()
        runner.set_manual_intent(7)  # left: -x
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and right.handle_xy[0] - st.state().handle_xy[0] < 0.03:
            runner.tick(0.02)
            time.sleep(0.02)
        t_back = time.monotonic() - t1
        left = st.state()
        runner.emergency_stop()
        _until(lambda: st.state().intent == 0, 5)
        _until(lambda: runner.tick(0.02) is not None and runner.session_id == sid
               and st.session_end() is not None, 10)  # fmt: skip
        end = st.session_end()
    engine.dispose()
    dx_right = right.handle_xy[0] - start.handle_xy[0]
    dx_left = left.handle_xy[0] - right.handle_xy[0]
    dy_right = right.handle_xy[1] - start.handle_xy[1]
    print(f"right: {dx_right * 100:.1f} cm (y drift {dy_right * 100:.1f} cm), "
          f"left: {dx_left * 100:.1f} cm; key to 1 cm: {t_1cm} s,"
          f" to 3 cm: {t_3cm:.2f} s; reversal to 3 cm back: {t_back:.2f} s")  # fmt: skip
    assert dx_right >= 0.03, dx_right
    assert dx_left <= -0.03, dx_left
    # it went sideways, not mostly forward/back
    assert abs(dy_right) < abs(dx_right)
    assert end is not None and end.session_id == sid and end.status == "emergency_stopped"


def test_the_runner_names_the_data_gaps_of_its_session(session_factory):
    """A gap the station's recorder announced is listed for its session only."""
    from myoreach_dashboard.records import PatientRecords
    from myoreach_dashboard.station_runner import StationSessionRunner

    st = RelayStation("ws://127.0.0.1:9", TOKEN)
    try:
        runner = StationSessionRunner(st, PatientRecords(session_factory))
        assert runner.gaps() == []
        for sid in (4, 5):
            st._take(p.DataGap(session_id=sid, stream="emg", first_index=100, n_samples=300,
                               t=2.0, duration_s=0.15))  # fmt: skip
        runner.session_id = 5
        (gap,) = runner.gaps()
        assert (gap.session_id, gap.n_samples) == (5, 300)
    finally:
        st.close()
