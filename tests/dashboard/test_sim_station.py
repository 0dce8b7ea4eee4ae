"""The dashboard over the sim server's real RobotStation (controller, safety, MuJoCo UR5)."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.tasks import WORKSPACE_CENTER
from myoreach_dashboard.records import PatientInput, PatientRecords
from myoreach_dashboard.runner import SessionPlan, SessionRunner
from myoreach_dashboard.sim_station import SimStation
from myoreach_sim.kinematics import HandleKinematics

from .conftest import CONSENT

DT = 1.0 / 60.0


@pytest.fixture(scope="module")
def station() -> SimStation:
    return SimStation()


def test_intent_right_moves_the_handle_right_and_q_is_the_arms(station: SimStation) -> None:
    station.reset()
    station.set_intent(3)
    for _ in range(60):
        s = station.step(DT)
    assert s.t == pytest.approx(1.0, abs=0.002)
    dx, dy = s.handle_xy - WORKSPACE_CENTER
    assert dx > 0.02 and abs(dy) < 0.1 * dx
    # The station senses the pose before its last 2 ms physics step: at ≤ 0.1 m/s the
    # forward kinematics of the latest q are at most 0.2 mm ahead.
    p, _ = HandleKinematics().pose(s.q)
    assert p[:2] == pytest.approx(s.handle_xy, abs=2e-4)


def test_emergency_stop_stops_and_latches(station: SimStation) -> None:
    station.reset()
    station.set_intent(1)
    for _ in range(30):
        station.step(DT)
    station.emergency_stop()
    for _ in range(30):  # the station decelerates to rest
        station.step(DT)
    stopped = station.state()
    station.set_intent(1)
    for _ in range(30):
        s = station.step(DT)
    assert s.safety == "emergency_stop" and s.intent == 0
    assert np.linalg.norm(s.handle_xy - stopped.handle_xy) < 1e-5
    station.reset()
    assert station.state().safety == "ok"


def test_pause_holds_and_mode_switch_rebuilds(station: SimStation) -> None:
    station.reset()
    station.pause(True)
    station.set_intent(3)
    for _ in range(30):
        s = station.step(DT)
    assert s.safety == "paused"
    assert np.linalg.norm(s.handle_xy - WORKSPACE_CENTER) < 1e-3
    station.set_mode("closed-loop")
    assert station.mode == "closed-loop"
    station.set_mode("open-loop")
    assert station.mode == "open-loop"
    with pytest.raises(ValueError):
        station.set_mode("sideways")
    with pytest.raises(ValueError):
        station.set_intent(11)


def test_virtual_patient_session_on_the_real_controller(session_factory) -> None:
    records = PatientRecords(session_factory)
    pid = records.create_patient(PatientInput(code="P-SIM"), consent=CONSENT).id
    runner = SessionRunner(SimStation(), records, trial_timeout=30.0)
    runner.start(SessionPlan(pid, None, "closed-loop", "sine2"))
    n = 0
    while runner.status == "running" and n < 60 * 30:
        runner.tick(DT)
        n += 1
    assert runner.status == "finished"
    m = runner.results[0].metrics
    assert runner.results[0].status == "completed"
    assert m["range_deviation"] > 0.97 and 0.9 < m["normalized_path_length"] < 1.1
    assert 0.5 < m["smoothness"] <= 1.0 and m["sparc"] < 0
