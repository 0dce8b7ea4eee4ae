"""The in-process station and the session runner, on the real UR5 kinematics and SQLite."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from myoreach.channels import CHANNEL_NAMES
from myoreach.storage import TrainingSession, Trial
from myoreach.tasks import DEFAULT_WORKSPACE, WORKSPACE_CENTER, get_path
from myoreach_dashboard.records import PatientInput, PatientRecords
from myoreach_dashboard.runner import RunnerError, SessionPlan, SessionRunner
from myoreach_dashboard.station import LocalStation, one_hot_probabilities
from myoreach_sim.kinematics import HandleKinematics
from myoreach_sim.ur5_model import HANDLE_HEIGHT

from .conftest import CONSENT

DT = 1.0 / 60.0


@pytest.fixture(scope="module")
def station() -> LocalStation:
    return LocalStation(speed=0.1)


@pytest.fixture
def runner(station: LocalStation, session_factory, grid) -> SessionRunner:
    from myoreach_dashboard.patient_emg import PatientEmg

    station.reset()
    return SessionRunner(
        station, PatientRecords(session_factory), trial_timeout=30.0, patient=PatientEmg(grid)
    )


@pytest.fixture
def patient_id(runner: SessionRunner) -> int:
    return runner.records.create_patient(PatientInput(code="P-1"), consent=CONSENT).id


def test_intent_moves_handle_and_joints_follow_by_ik(station: LocalStation) -> None:
    station.reset()
    station.set_intent(3)  # right: +x
    for _ in range(30):
        s = station.step(DT)
    assert s.handle_xy == pytest.approx(
        WORKSPACE_CENTER + np.array([0.1 * 30 * DT, 0.0]), abs=1e-12
    )
    p, r = HandleKinematics().pose(s.q)
    assert p == pytest.approx([*s.handle_xy, HANDLE_HEIGHT], abs=1e-5)
    assert r[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-5)  # handle hangs down
    assert s.emg.shape == (0, 11) and s.emg.dtype == np.float32  # EMG is the runner's patient


def test_handle_stays_in_workspace(station: LocalStation) -> None:
    station.reset()
    station.set_intent(1)  # forward until the border
    for _ in range(150):
        s = station.step(DT)
    assert s.handle_xy[1] == pytest.approx(DEFAULT_WORKSPACE.upper[1])


def test_emergency_stop_latches_until_reset(station: LocalStation) -> None:
    station.reset()
    station.set_intent(7)
    station.step(DT)
    station.emergency_stop()
    stopped = station.state()
    station.set_intent(7)
    for _ in range(10):
        s = station.step(DT)
    assert s.safety == "emergency_stop" and s.intent == 0
    np.testing.assert_array_equal(s.handle_xy, stopped.handle_xy)
    np.testing.assert_array_equal(s.q, stopped.q)
    station.reset()
    assert station.state().safety == "ok"


def test_bad_commands_raise_and_change_nothing(station: LocalStation) -> None:
    station.reset()
    before = station.state()
    with pytest.raises(ValueError, match="intent"):
        station.set_intent(9)
    with pytest.raises(ValueError, match="probabilities"):
        station.set_intent(1, np.ones(3))
    with pytest.raises(ValueError, match="workspace"):
        station.reset(np.array([1.0, 1.0]))
    assert station.state().intent == before.intent
    np.testing.assert_array_equal(station.state().handle_xy, before.handle_xy)


def test_one_hot_probabilities_sum_to_one() -> None:
    p = one_hot_probabilities(4, 0.6)
    assert p.sum() == pytest.approx(1.0) and p[4] == 0.6 and p.argmax() == 4


def _run(runner: SessionRunner, max_steps: int = 60 * 40) -> int:
    n = 0
    while runner.status == "running" and n < max_steps:
        runner.tick(DT)
        n += 1
    return n


def test_virtual_patient_completes_the_circle_and_metrics_are_stored(
    runner: SessionRunner, patient_id: int, session_factory
) -> None:
    sid = runner.start(SessionPlan(patient_id, None, "open-loop", "circle", n_trials=2))
    n = _run(runner)
    assert runner.status == "finished"
    # Two passes of 2π·0.1 m at 0.1 m/s: about 6.3 s each (the tracker's 1 cm end tolerance).
    assert 2 * 5.5 < n * DT < 2 * 7.5
    assert [r.status for r in runner.results] == ["completed", "completed"]
    m = runner.results[0].metrics
    assert m["range_deviation"] > 0.97
    assert 0.85 < m["normalized_path_length"] < 1.1
    assert m["mean_speed"] == pytest.approx(0.1, rel=0.02)
    with session_factory() as db:
        s = db.get(TrainingSession, sid)
        assert s is not None and s.status == "completed"
        trials = db.query(Trial).filter_by(session_id=sid).order_by(Trial.index).all()
        assert [t.status for t in trials] == ["completed", "completed"]
        assert trials[0].metrics is not None
        assert trials[0].metrics.smoothness == pytest.approx(m["smoothness"])


def test_pause_holds_and_stop_stores_a_stopped_trial(
    runner: SessionRunner, patient_id: int, session_factory
) -> None:
    sid = runner.start(SessionPlan(patient_id, None, "closed-loop", "sine1"))
    for _ in range(30):
        runner.tick(DT)
    runner.pause()
    held = runner.station.state().handle_xy
    for _ in range(30):
        runner.tick(DT)
    np.testing.assert_array_equal(runner.station.state().handle_xy, held)
    runner.resume()
    for _ in range(30):
        runner.tick(DT)
    assert not np.allclose(runner.station.state().handle_xy, held)
    runner.stop()
    assert runner.status == "finished" and runner.results[-1].status == "stopped"
    with session_factory() as db:
        s = db.get(TrainingSession, sid)
        assert s is not None and s.status == "stopped"


def test_emergency_stop_ends_session_and_blocks_start(
    runner: SessionRunner, patient_id: int, session_factory
) -> None:
    plan = SessionPlan(patient_id, None, "open-loop", "co-ptp")
    sid = runner.start(plan)
    for _ in range(20):
        runner.tick(DT)
    runner.emergency_stop()
    assert runner.status == "emergency_stop"
    xy = runner.station.state().handle_xy
    for _ in range(20):
        runner.tick(DT)
    np.testing.assert_array_equal(runner.station.state().handle_xy, xy)
    with pytest.raises(RunnerError, match="emergency"):
        runner.start(plan)
    with session_factory() as db:
        s = db.get(TrainingSession, sid)
        assert s is not None and s.status == "emergency_stopped"
        assert db.query(Trial).filter_by(session_id=sid).one().status == "interrupted"
    runner.reset()
    assert runner.status == "idle"


def test_a_stop_latched_at_the_station_blocks_start_until_reset(
    runner: SessionRunner, patient_id: int, session_factory
) -> None:
    """A stop the runner did not press (the robot's own, or another client's) blocks a start
    too; nothing is recorded until the station is reset."""
    plan = SessionPlan(patient_id, None, "open-loop", "co-ptp")
    runner.station.emergency_stop()
    assert runner.status == "idle"
    with pytest.raises(RunnerError, match="emergency stop is latched"):
        runner.start(plan)
    with session_factory() as db:
        assert db.query(TrainingSession).filter_by(patient_id=patient_id).count() == 0
    runner.reset()
    assert runner.start(plan) > 0 and runner.status == "running"
    runner.stop()


def test_manual_source_follows_the_held_direction(runner: SessionRunner, patient_id: int) -> None:
    runner.start(SessionPlan(patient_id, None, "open-loop", "sine2", source="manual"))
    start = get_path("sine2").start
    runner.set_manual_intent(3)
    for _ in range(30):
        runner.tick(DT)
    assert runner.station.state().handle_xy == pytest.approx(
        start + np.array([0.05, 0.0]), abs=1e-9
    )
    runner.set_manual_intent(0)
    for _ in range(10):
        runner.tick(DT)
    assert runner.station.state().handle_xy == pytest.approx(
        start + np.array([0.05, 0.0]), abs=1e-9
    )
    with pytest.raises(RunnerError):
        runner.set_manual_intent(12)
    runner.stop()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "sideways"},
        {"path": "square"},
        {"n_trials": 0},
        {"source": "telepathy"},
    ],
)
def test_invalid_plans_raise(kwargs) -> None:
    base = {"patient_id": 1, "clinician_id": None, "mode": "open-loop", "path": "circle"}
    with pytest.raises(RunnerError):
        SessionPlan(**(base | kwargs))


def test_commands_in_the_wrong_state_raise(runner: SessionRunner) -> None:
    for command in (runner.pause, runner.resume, runner.stop):
        with pytest.raises(RunnerError):
            command()
    assert runner.status == "idle"


def test_runner_emg_is_the_virtual_patient_pushing_the_applied_intent(
    runner: SessionRunner, patient_id: int
) -> None:
    """60 ticks of 1/60 s give exactly 2000 samples (the fractions carry over); pushing right
    (manual intent 3) is louder than the idle rest, on the patient's lateral muscles."""
    idle = np.vstack([runner.tick(DT).emg for _ in range(60)])
    assert idle.shape == (2000, 11) and idle.dtype == np.float32
    runner.start(SessionPlan(patient_id, None, "open-loop", "sine2", source="manual"))
    runner.set_manual_intent(3)
    push = np.vstack([runner.tick(DT).emg for _ in range(60)])[1000:]  # after the force onset
    runner.stop()
    rms_idle = np.sqrt(np.mean(idle.astype(np.float64) ** 2, axis=0))
    rms_push = np.sqrt(np.mean(push.astype(np.float64) ** 2, axis=0))
    names = dict(zip(CHANNEL_NAMES, rms_push / rms_idle, strict=True))
    assert max(names.values()) > 3
    # class 3 (right) is abductor / external-rotator work (docs/virtual_patient.md)
    assert names["middle_deltoid"] > names["pectoralis_major"]


def test_robot_samples_share_one_time_base_across_passes_and_stops_keep_their_status(
    runner: SessionRunner, patient_id: int, session_factory
) -> None:
    """The in-process station restarts its clock at each pass (a re-home): the stored samples
    are still in seconds since the session start, increasing, and each pass's own times
    bracket them; a stopped pass is stored ``stopped`` and kept out of the progress."""
    from sqlalchemy import select

    from myoreach.storage import RobotSample

    sid = runner.start(SessionPlan(patient_id, None, "open-loop", "circle", n_trials=3))
    while len(runner.results) < 1:
        runner.tick(DT)
    for _ in range(60):
        runner.tick(DT)
    runner.stop()
    with session_factory() as db:
        t = [v for (v,) in db.execute(select(RobotSample.t).where(RobotSample.session_id == sid)
                                      .order_by(RobotSample.id))]  # fmt: skip
        trials = db.query(Trial).filter_by(session_id=sid).order_by(Trial.index).all()
        assert [tr.status for tr in trials] == ["completed", "stopped"]
        assert trials[1].metrics is not None  # the stopped pass is scored
        assert trials[0].t_start == 0.0 < trials[0].t_end <= trials[1].t_start < trials[1].t_end
    assert t[0] > 0 and all(b > a for a, b in itertools.pairwise(t))
    assert t[-1] == pytest.approx(trials[1].t_end, abs=DT)
    p = runner.records.progress(patient_id)
    assert [pt.n_trials for s in p.series for pt in s.points if pt.session_id == sid] == [1]


def test_the_emergency_stop_does_not_wait_for_the_runner_lock(
    runner: SessionRunner, patient_id: int
) -> None:
    """Whatever holds the runner (a start, a slow database), the station's e-stop is latched
    at once; the runner's own bookkeeping follows."""
    import threading
    import time

    runner.start(SessionPlan(patient_id, None, "open-loop", "circle"))
    entered = threading.Event()
    release = threading.Event()

    def hold() -> None:
        with runner._lock:
            entered.set()
            release.wait(5)

    holder = threading.Thread(target=hold)
    holder.start()
    entered.wait(5)
    done = threading.Event()
    threading.Thread(target=lambda: (runner.emergency_stop(), done.set())).start()
    deadline = time.monotonic() + 2
    while runner.station.state().safety != "emergency_stop":
        assert time.monotonic() < deadline, "the e-stop waited for the lock"
        time.sleep(0.001)
    assert not done.is_set()  # the bookkeeping still waits; the arm does not
    release.set()
    holder.join(5)
    assert done.wait(5) and runner.status == "emergency_stop"


def test_a_session_under_the_patients_plan_is_stored_with_it_or_refused(
    runner: SessionRunner, patient_id: int
) -> None:
    from datetime import timedelta

    from myoreach.services.plans import PlanFields, utc_today

    today = utc_today()
    records = runner.records
    plan = PlanFields("closed-loop", ("circle", "sine1"), 3, 1, today, today + timedelta(days=6))
    plan_id = records.prescribe_plan(patient_id, plan, "dr_ada")
    t = records.treatment(patient_id)
    assert t.plan_id == plan_id and t.prescription is not None
    assert (t.prescription.path, t.prescription.passes) == ("circle", 1)
    # the service's rules, as the dashboard's message: another exercise than the plan's
    base = {"patient_id": patient_id, "clinician_id": None, "path": "circle",
            "plan_id": plan_id}  # fmt: skip
    with pytest.raises(RunnerError, match="prescribes closed-loop"):
        runner.start(SessionPlan(mode="open-loop", **base))  # type: ignore[arg-type]
    with runner.records.session_factory() as db:
        assert db.query(TrainingSession).count() == 0  # nothing written
    sid = runner.start(SessionPlan(mode="closed-loop", **base))  # type: ignore[arg-type]
    runner.stop()
    with runner.records.session_factory() as db:
        s = db.get(TrainingSession, sid)
        assert s is not None and s.plan_id == plan_id
    # an overlapping plan is refused with the service's message, nothing stored
    from myoreach_dashboard.records import RecordError

    with pytest.raises(RecordError, match="may not overlap"):
        records.prescribe_plan(patient_id, plan, "dr_ada")
    records.end_plan(patient_id, plan_id, today, "dr_ada")
    assert records.treatment(patient_id).plan is not None
    assert records.treatment(patient_id, day=today + timedelta(days=1)).plan is None
