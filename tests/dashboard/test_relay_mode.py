"""The dashboard's session controls on the live station, tried as a clinic uses them: real
relay, robot, host, station recorder and virtual-patient processes; the dashboard's
:class:`StationSessionRunner` over its :class:`RelayStation`.

Sessions back to back with a Stop in pass 2; the e-stop pressed while a start is still
waiting for the station; a dashboard that restarts mid-session and takes it over; a station
that is not there."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import select

from myoreach.live.session_runner import prepare_station
from myoreach.storage import TrainingSession, Trial, make_engine, make_session_factory
from myoreach_dashboard.records import PatientRecords
from myoreach_dashboard.relay_station import RelayStation
from myoreach_dashboard.runner import RunnerError, SessionPlan
from myoreach_dashboard.station_runner import StationSessionRunner

from .conftest import CONSENT
from .station_processes import station_processes

pytestmark = pytest.mark.slow

TOKEN = "station-secret"
DT = 1.0 / 60.0


def _until(runner: StationSessionRunner, cond, timeout: float = 60.0) -> None:  # type: ignore[no-untyped-def]
    """Tick the runner (as the dashboard's control loop does) until ``cond()``."""
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, (runner.status, runner.trial_status, runner.results)
        runner.tick(DT)
        time.sleep(DT)


@pytest.fixture(scope="module")
def station_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, int]:
    """Data dir with the virtual patient's grid and registered model (built once)."""
    d = tmp_path_factory.mktemp("relay_mode")
    db = f"sqlite:///{d / 'myoreach.db'}"
    pid = prepare_station(d, db, lambda _m: None)
    return d, db, pid


@pytest.fixture(scope="module")
def live(station_dir: tuple[Path, str, int]) -> Iterator[tuple[str, PatientRecords, int]]:
    d, db, pid = station_dir
    engine = make_engine(db)
    with station_processes(
        d, db, TOKEN,
        [
            ["robot-process", "--mode", "open-loop"],
            ["host-process", "--patient-id", str(pid)],
            ["recorder-process"],
            ["virtual-patient", "--path", "circle", "--wait-for-trial"],
        ],
    ) as url:  # fmt: skip
        yield url, PatientRecords(make_session_factory(engine)), pid
    engine.dispose()


def _runner(url: str, records: PatientRecords) -> tuple[RelayStation, StationSessionRunner]:
    view = RelayStation(url, TOKEN)
    view.wait_connected(10)
    runner = StationSessionRunner(view, records, trial_timeout=90.0)
    _until(runner, lambda: not runner.station_problem())
    return view, runner


def test_sessions_back_to_back_with_a_stop_in_pass_2(live) -> None:
    """Three passes of the circle, stopped in pass 2; then two passes of sine 1 in closed
    loop. The virtual patient follows every pass (its tracker restarts at each one), every
    pass is stored with its true status, and what the runner shows is what is stored."""
    url, records, pid = live
    view, runner = _runner(url, records)
    try:
        first = runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=3))
        _until(runner, lambda: len(runner.results) == 1, 90)
        _until(runner, lambda: runner.trial == 1 and runner.trial_status == "running"
               and runner.progress > 0.15, 60)  # fmt: skip
        runner.stop()
        _until(runner, lambda: runner.status == "finished")
        shown_first = list(runner.results)
        second = runner.start(SessionPlan(pid, None, "closed-loop", "sine1", n_trials=2))
        _until(runner, lambda: runner.status == "finished", 150)
        shown_second = list(runner.results)
    finally:
        view.close()
    assert [(r.index, r.status) for r in shown_first] == [(0, "completed"), (1, "stopped")]
    assert [(r.index, r.status) for r in shown_second] == [(0, "completed"), (1, "completed")]
    with records.session_factory() as db:
        s1, s2 = db.get(TrainingSession, first), db.get(TrainingSession, second)
        assert (s1.status, s2.status) == ("stopped", "completed")
        assert s1.planned_passes == 3 and "stopped" in s1.end_reason
        for shown, sid in ((shown_first, first), (shown_second, second)):
            stored = {t.index: t for t in db.scalars(select(Trial).where(Trial.session_id == sid))}
            for r in shown:  # one metric value everywhere
                m = stored[r.index].metrics
                assert stored[r.index].status == r.status
                assert m is not None and m.smoothness == r.metrics["smoothness"]
                assert m.range_deviation == r.metrics["range_deviation"]
    # the virtual patient followed the second pass of the session too (its tracker was reset)
    assert shown_second[1].metrics["normalized_path_length"] > 0.5


def test_an_adaptive_session_from_the_dashboard_sets_and_stores_each_pass(live) -> None:
    """The Session tab's assistance goes with the planned session; the station's session
    service sets pass 2 from pass 1's error; the runner shows what is stored."""
    from myoreach.tasks.assistance import PassAssistance, assistance_from, next_assistance

    url, records, pid = live
    view, runner = _runner(url, records)
    aan = {"adaptive": True, "guidance": 0.8, "speed": 1.0, "guidance_min": 0.2,
           "guidance_max": 1.0, "speed_min": 0.9, "speed_max": 1.1,
           "target_error_mm": 5.0}  # fmt: skip
    try:
        sid = runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=2,
                                       assistance=aan))  # fmt: skip
        _until(runner, lambda: runner.status == "finished", 150)
        shown, adaptive = dict(runner.assistance), runner.adaptive
    finally:
        view.close()
    with records.session_factory() as db:
        s = db.get(TrainingSession, sid)
        trials = db.scalars(select(Trial).where(Trial.session_id == sid)
                            .order_by(Trial.index)).all()  # fmt: skip
        assert s is not None and s.assistance == aan
        assert [t.status for t in trials] == ["completed", "completed"]
        stored = [(t.guidance, t.speed, t.assistance_note) for t in trials]
        first = trials[0].metrics
        assert first is not None
        error_mm = 1000.0 * first.extra["rms_distance"]
    assert adaptive and shown == {0: stored[0], 1: stored[1]}
    change = next_assistance(assistance_from(aan), PassAssistance(0.8, 1.0), completed=True,
                             rms_error_mm=error_mm)  # fmt: skip
    assert stored[0] == (0.8, 1.0, "")
    assert stored[1] == (change.level.guidance, change.level.speed, change.note)


def test_the_estop_does_not_wait_for_a_start_in_progress(live) -> None:
    """A start waits (in its own thread, as a viser callback does) for the station; the
    e-stop pressed meanwhile is sent at once and the session ends emergency-stopped."""
    url, records, pid = live
    view, runner = _runner(url, records)
    errors: list[BaseException] = []

    def start() -> None:
        try:
            runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=2))
        except BaseException as exc:
            errors.append(exc)

    try:
        thread = threading.Thread(target=start)
        thread.start()
        time.sleep(0.01)
        t0 = time.monotonic()
        runner.emergency_stop()
        took = time.monotonic() - t0
        thread.join(10)
        _until(runner, lambda: view.session_end() is not None
               and runner.status == "emergency_stop", 20)  # fmt: skip
        end = view.session_end()
        with pytest.raises(RunnerError, match="emergency stop"):
            runner.start(SessionPlan(pid, None, "open-loop", "circle"))
        runner.reset()
        _until(runner, lambda: view.state().safety == "ok", 10)
    finally:
        view.close()
    assert took < 0.05  # no lock, no network round trip
    # the e-stop reached the robot after the session started (emergency-stopped), or before
    # (the robot refuses a session while its stop is latched): never a running session
    assert end is not None
    assert end.status == "emergency_stopped" or (
        end.status == "interrupted" and "latched" in end.reason
    ), end
    assert not errors or "emergency" in str(errors[0])


def test_a_restarted_dashboard_takes_over_the_paused_session(live) -> None:
    url, records, pid = live
    view, runner = _runner(url, records)
    try:
        sid = runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=2))
        _until(runner, lambda: runner.trial_status == "running")
    finally:
        view.close()  # the dashboard process dies: the station pauses the session
    view2, runner2 = _runner(url, records)
    try:
        _until(runner2, lambda: runner2.session_id == sid and runner2.status == "paused", 20)
        assert "dashboard" in runner2.pause_reason
        runner2.resume()
        _until(runner2, lambda: runner2.status == "running", 10)
        runner2.stop()
        _until(runner2, lambda: runner2.status == "finished", 20)
    finally:
        view2.close()
    with records.session_factory() as db:
        assert db.get(TrainingSession, sid).status == "stopped"


def test_no_station_refuses_the_start_and_writes_nothing(session_factory) -> None:
    from .conftest import CLINICIAN_ID, free_port

    records = PatientRecords(session_factory)
    from myoreach_dashboard.records import PatientInput

    new = PatientInput(code="P-OFF")
    pid = records.create_patient(new, consent=CONSENT, creator_id=CLINICIAN_ID).id
    view = RelayStation(f"ws://127.0.0.1:{free_port()}/", TOKEN)
    try:
        runner = StationSessionRunner(view, records)
        assert "link to the station is down" in runner.station_problem()
        with pytest.raises(RunnerError, match="cannot run a session"):
            runner.start(SessionPlan(pid, None, "open-loop", "circle"))
        assert runner.status == "idle"
    finally:
        view.close()
    with session_factory() as db:
        assert db.query(TrainingSession).filter_by(patient_id=pid).count() == 0
