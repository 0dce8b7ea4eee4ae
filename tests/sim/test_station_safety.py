"""RobotStation: the safety limits hold when a test tries to break them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from myoreach.tasks import DEFAULT_WORKSPACE
from myoreach_sim.controller import ControllerConfig, Mode
from myoreach_sim.safety import SafetyConfig
from myoreach_sim.station import InvalidCommandError, RobotStation, StationConfig

PERIOD = 0.025


def drive(station: RobotStation, cls: int, duration: float, direction=None) -> list:
    """Send ``cls`` every 25 ms for ``duration`` s; returns the states at 125 Hz."""
    states = []
    end = station.t + duration
    next_intent = station.t
    while station.t < end - 1e-9:
        if station.t >= next_intent - 1e-9:
            station.submit_intent(cls, station.t)
            if direction is not None:
                station.set_patient_direction(np.asarray(direction, dtype=float))
            next_intent += PERIOD
        station.step_until(station.t + 0.008)
        states.append(station.state())
    return states


def idle(station: RobotStation, duration: float) -> list:
    states = []
    end = station.t + duration
    while station.t < end - 1e-9:
        station.step_until(station.t + 0.008)
        states.append(station.state())
    return states


def test_moves_at_the_documented_speed():
    station = RobotStation()
    states = drive(station, 3, 1.5)
    assert states[-1].speed == pytest.approx(0.075, rel=0.02)
    assert states[-1].velocity[0] > 0.07  # class 3 = right = +x
    assert states[-1].limits == ()


def test_command_stream_that_stops_brings_the_arm_to_rest():
    station = RobotStation()
    drive(station, 1, 1.0)
    t_stop = station.t
    assert station.state().speed > 0.05
    after = idle(station, 0.6)
    at_05 = [s for s in after if s.t >= t_stop + 0.5]
    assert all(s.speed < 1e-3 for s in at_05)
    assert after[-1].stale
    assert "stale_intent" in after[-1].limits
    assert after[-1].intent == 0
    # the first 200 ms (deadline) it still moved
    assert after[0].speed > 0.05


def test_slightly_future_stamp_counts_as_now():
    station = RobotStation()
    station.step_until(0.5)
    station.submit_intent(3, 0.9)  # clock jitter: 0.4 s ahead, taken as t = 0.5 s
    assert station.state().intent_age == 0.0
    states = idle(station, 0.8)
    assert states[-1].stale
    assert states[-1].speed < 1e-3


def test_late_intent_is_ignored():
    station = RobotStation()
    station.step_until(1.0)
    station.submit_intent(3, 0.5)  # 500 ms old on arrival, deadline 200 ms
    idle(station, 0.5)
    assert station.state().speed < 1e-3
    assert station.state().intent == 0


def test_push_out_of_the_workspace_stops_at_the_edge():
    upper_x = DEFAULT_WORKSPACE.upper[0]
    station = RobotStation(StationConfig(start_xy=(upper_x - 0.06, -0.525)))
    states = drive(station, 3, 2.0)
    xs = np.array([s.position[0] for s in states])
    assert xs.max() <= upper_x
    assert xs.max() > upper_x - 0.005  # it does go up to the edge
    assert states[-1].speed < 0.005
    assert "workspace" in states[-1].limits
    # it slowed before the edge (within the 30 mm margin) instead of at it
    near = [s.speed for s in states if upper_x - s.position[0] < 0.01]
    assert max(near) < 0.025


def test_push_out_diagonally_in_closed_loop_with_the_hand_pushing():
    lower = DEFAULT_WORKSPACE.lower
    station = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP, start_xy=(-0.25, -0.64)))
    d = np.array([-1.0, -1.0]) / math.sqrt(2.0)
    states = drive(station, 6, 2.0, direction=d)
    xy = np.array([s.position[:2] for s in states])
    assert np.all(xy >= lower)
    assert DEFAULT_WORKSPACE.contains_points(xy).all()
    assert not station.protective_stop


def test_tcp_speed_limit_holds_against_an_aggressive_controller():
    config = StationConfig(controller=ControllerConfig(velocity_scale=1.0))  # 0.6 m/s wanted
    station = RobotStation(config)
    states = drive(station, 5, 0.5)
    speeds = np.array([s.speed for s in states])
    assert speeds.max() <= 0.25
    assert speeds.max() > 0.24
    assert "tcp_speed" in states[-1].limits


def test_joint_speed_limit():
    config = StationConfig(safety=SafetyConfig(joint_speed_limit=0.05))
    station = RobotStation(config)
    states = drive(station, 3, 1.0)
    qd = np.array([s.q_dot for s in states])
    assert np.abs(qd).max() <= 0.05
    assert "joint_speed" in states[-1].limits


def test_joint_acceleration_limit():
    config = StationConfig(
        controller=ControllerConfig(velocity_scale=1.0, blend_time=0.002),
        safety=SafetyConfig(joint_accel_limit=0.5),
    )
    station = RobotStation(config)
    prev = np.zeros(6)
    station.submit_intent(1, 0.0)
    hit = False
    for _ in range(100):
        station.step()
        cmd = station.limiter.q_dot_prev
        assert np.abs(cmd - prev).max() <= 0.5 * 0.002 + 1e-12
        prev = cmd.copy()
        hit |= "joint_accel" in station.state().limits
    assert hit


def test_force_spike_triggers_a_latched_protective_stop():
    station = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP))
    drive(station, 1, 0.8, direction=(0.0, 1.0))
    assert station.state().speed > 0.05
    station.apply_external_force(np.array([60.0, 0.0, 0.0]), 0.05)
    states = drive(station, 1, 0.6, direction=(0.0, 1.0))
    assert station.protective_stop
    assert states[-1].protective_stop
    assert "force" in states[-1].limits
    assert states[-1].speed < 1e-3
    assert max(abs(s.ft_force[0]) for s in states) > 40.0
    station.reset_estop()
    states = drive(station, 5, 1.0, direction=(0.0, -1.0))
    assert not station.protective_stop
    assert states[-1].velocity[1] < -0.05


def test_emergency_stop_during_motion_latches_until_reset():
    station = RobotStation()
    drive(station, 7, 1.0)
    assert station.state().speed > 0.05
    station.estop()
    states = drive(station, 7, 0.5)  # intents keep coming: ignored
    assert all(s.estop for s in states)
    stopped = [s for s in states if s.t >= states[0].t + 0.2]
    assert all(s.speed < 1e-3 for s in stopped)
    assert "estop" in states[-1].limits
    assert states[-1].intent == 0
    station.reset_estop()
    states = drive(station, 7, 1.0)
    assert not states[-1].estop
    assert states[-1].velocity[0] < -0.05  # left again


@pytest.mark.parametrize(
    ("cls", "stamp", "intensity"),
    [
        (1, float("nan"), None),
        (1, float("inf"), None),
        (1, 1e6, None),  # far in the future: would keep the intent alive
        (1, 0.0, float("nan")),
        (1, 0.0, -1.0),
        (9, 0.0, None),
        (-1, 0.0, None),
        (1.5, 0.0, None),
        (True, 0.0, None),
        ("3", 0.0, None),
    ],
)
def test_bad_commands_are_rejected_and_change_nothing(cls, stamp, intensity):
    station = RobotStation()
    drive(station, 3, 0.3)
    before = station.state()
    with pytest.raises(InvalidCommandError):
        station.submit_intent(cls, stamp, intensity)
    assert station.state() == before
    assert station.controller.intent == 3
    drive(station, 3, 0.1)  # still running normally
    assert station.state().intent == 3


def test_bad_external_inputs_are_rejected():
    station = RobotStation()
    with pytest.raises(InvalidCommandError):
        station.apply_external_force(np.array([np.nan, 0.0, 0.0]), 0.1)
    with pytest.raises(InvalidCommandError):
        station.step_until(float("nan"))
    with pytest.raises(ValueError):
        station.set_patient_direction(np.array([np.nan, 1.0]))
    with pytest.raises(ValueError):
        SafetyConfig(tcp_speed_limit=float("nan"))
    with pytest.raises(ValueError, match="inside the workspace"):
        StationConfig(start_xy=(0.5, -0.525))
    with pytest.raises(ValueError):
        StationConfig(mode="sideways")
    assert StationConfig(mode="closed-loop").mode is Mode.CLOSED_LOOP


def test_deterministic_given_a_seed():
    runs = []
    for seed in (7, 7, 8):
        station = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP, seed=seed))
        drive(station, 2, 0.4, direction=(0.7071, 0.7071))
        runs.append(station.state())
    assert runs[0] == runs[1]
    assert runs[0].ft_force != runs[2].ft_force


def test_state_as_dict_is_json_ready():
    station = RobotStation()
    assert station.state().as_dict()["intent_age"] is None
    drive(station, 4, 0.1)
    d = station.state().as_dict()
    round_trip = json.loads(json.dumps(d))
    assert round_trip == d
    assert set(d) >= {
        "t",
        "q",
        "q_dot",
        "position",
        "velocity",
        "ft_force",
        "ft_torque",
        "intent",
        "virtual_force",
        "mode",
        "limits",
        "estop",
        "protective_stop",
        "stale",
    }
    assert len(d["q"]) == 6
    assert d["intent"] == 4
    assert d["mode"] == "open-loop"


def test_at_rest_the_force_sensor_reads_zero_after_gravity_compensation():
    station = RobotStation(StationConfig(ft_noise=0.0))
    idle(station, 0.5)
    np.testing.assert_allclose(station.state().ft_force, 0.0, atol=0.05)
    # with the hand pushing 3 N to the right and the arm stopped (e-stop), the sensor sees it
    station.estop()
    station.apply_external_force(np.array([3.0, 0.0, 0.0]), 1.0)
    idle(station, 0.3)
    np.testing.assert_allclose(station.state().ft_force, [3.0, 0.0, 0.0], atol=0.05)


def test_closed_loop_rest_does_not_creep_on_sensor_noise():
    station = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP, ft_noise=0.2))
    states = drive(station, 0, 2.0, direction=(0.0, 0.0))
    assert max(s.speed for s in states[-50:]) < 1e-3
    p0 = np.array(states[0].position)
    assert np.linalg.norm(np.array(states[-1].position) - p0) < 1e-3


def test_proportional_control_follows_the_reported_intensity():
    speeds = {}
    for proportional, intensity in ((False, 0.25), (True, 0.25), (True, 0.5)):
        config = StationConfig(controller=ControllerConfig(proportional=proportional))
        station = RobotStation(config)
        end = 1.2
        while station.t < end:
            station.submit_intent(1, station.t, intensity)
            station.step_until(station.t + PERIOD)
        speeds[(proportional, intensity)] = station.state().speed
    assert speeds[(False, 0.25)] == pytest.approx(0.075, rel=0.02)  # off: intensity ignored
    assert speeds[(True, 0.25)] == pytest.approx(0.0375, rel=0.02)  # half the reference
    assert speeds[(True, 0.5)] == pytest.approx(0.075, rel=0.02)


def test_reset_starts_over_like_a_new_station():
    fresh = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP, seed=4))
    drive(fresh, 3, 0.3, direction=(1.0, 0.0))
    reused = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP, seed=4))
    drive(reused, 7, 0.5, direction=(-1.0, 0.0))
    reused.estop()
    reused.reset()
    assert reused.t == 0.0
    assert not reused.estopped
    drive(reused, 3, 0.3, direction=(1.0, 0.0))
    assert reused.state() == fresh.state()
    reused.reset(start_xy=(0.1, -0.6))
    np.testing.assert_allclose(reused.state().position[:2], (0.1, -0.6), atol=1e-3)
    with pytest.raises(ValueError, match="inside the workspace"):
        reused.reset(start_xy=(1.0, 0.0))


def test_mode_switches_between_sessions_only_at_rest():
    station = RobotStation(StationConfig(mode=Mode.OPEN_LOOP, seed=3))
    station.step_until(0.2)
    with pytest.raises(InvalidCommandError, match="mode must be"):
        station.set_mode("fast")
    # moving: refused, nothing changes
    for _ in range(40):
        station.submit_intent(3, station.t)
        station.step_until(station.t + 0.025)
    assert station.state().mode == "open-loop"
    with pytest.raises(InvalidCommandError, match="not at rest"):
        station.set_mode(Mode.CLOSED_LOOP)
    assert station.state().mode == "open-loop"
    assert station.controller.force_magnitude == pytest.approx(4.0)
    # at rest again: switches, with the closed-loop force and the hand on the handle
    station.submit_intent(0, station.t)
    station.step_until(station.t + 1.5)
    station.set_mode("closed-loop")
    assert station.state().mode == "closed-loop"
    assert station.controller.force_magnitude == pytest.approx(6.5)
    x0 = station.position[0]
    for _ in range(40):
        station.submit_intent(3, station.t)
        station.step_until(station.t + 0.025)
    assert station.position[0] > x0 + 0.02  # closed loop moves right on the new force
    station.set_mode(Mode.CLOSED_LOOP)  # same mode: no-op even while moving


def test_move_to_goes_straight_at_the_homing_speed_and_ignores_intents_meanwhile():
    from myoreach_sim.station import MOVE_SPEED

    station = RobotStation()
    start = np.array(station.position[:2])
    target = np.array([-0.2, -0.45])
    station.move_to(target)
    states = []
    while station.moving and station.t < 20:
        station.submit_intent(3, station.t)  # the classifier pushes right: ignored
        station.step_until(station.t + 0.008)
        states.append(station.state())
    assert not station.moving and station.t < 8
    assert np.hypot(*(np.array(station.position[:2]) - target)) < 2e-3
    speeds = [s.speed for s in states]
    assert max(speeds) <= 1.05 * MOVE_SPEED  # never near the 0.25 m/s limit
    assert all(s.intent == 0 for s in states)
    # straight line: every point stays near the segment start -> target
    d = target - start
    normal = np.array([-d[1], d[0]]) / np.hypot(*d)
    assert max(abs(float(np.dot(np.array(s.position[:2]) - start, normal))) for s in states) < 3e-3
    assert all(s.t > 0 for s in states) and states[-1].t > states[0].t  # the clock runs on


def test_move_to_is_refused_outside_the_workspace_and_while_a_stop_is_latched():
    station = RobotStation()
    for bad in ((0.5, -0.525), (0.0, -0.2), (float("nan"), -0.5), (0.0,)):
        with pytest.raises(InvalidCommandError):
            station.move_to(bad)  # type: ignore[arg-type]
        assert not station.moving
    station.estop()
    with pytest.raises(InvalidCommandError, match="latched"):
        station.move_to((0.1, -0.525))
    assert not station.moving


def test_an_estop_or_a_hold_during_a_move_stops_it_at_once():
    for interrupt in ("estop", "hold"):
        station = RobotStation()
        station.move_to((0.2, -0.525))
        idle(station, 0.8)
        assert station.state().speed > 0.05
        if interrupt == "estop":
            station.estop()
        else:
            station.set_hold(True)
        after = idle(station, 0.2)
        assert not station.moving
        assert all(s.speed < 1e-3 for s in after[-5:]), interrupt  # rest within 0.2 s
        station.submit_intent(3, station.t)
        assert all(s.speed < 1e-3 for s in idle(station, 0.3)), interrupt


def test_a_hold_ignores_intents_until_released_and_is_not_latched():
    station = RobotStation()
    drive(station, 3, 0.8)
    station.set_hold(True)
    held = drive(station, 3, 0.5)
    assert held[-1].speed < 1e-3 and held[-1].intent == 0
    assert "hold" in held[-1].limits
    station.set_hold(False)
    moving = drive(station, 3, 1.0)
    assert moving[-1].speed > 0.05 and not station.estopped


def test_a_skipped_stretch_of_time_ages_the_intent_and_replays_nothing() -> None:
    """``skip_to`` (a simulation that fell behind real time): the clock jumps, the arm is
    where it was, the intent it was following has aged past the deadline, so the next
    control period stops it; a skip backwards or to a non-finite time changes nothing."""
    from myoreach_sim.safety import LIMIT_STALE_INTENT

    station = RobotStation()
    drive(station, 3, 0.5)
    moving = station.state()
    assert moving.speed > 0.02
    t, xy, steps = station.t, station.position[:2].copy(), station._n_steps
    assert station.skip_to(t + 0.5) == pytest.approx(0.5)
    assert station.t == pytest.approx(t + 0.5)
    assert station._n_steps == steps  # nothing simulated
    np.testing.assert_array_equal(station.position[:2], xy)
    station.step_until(station.t + 0.004)
    assert LIMIT_STALE_INTENT in station.state().limits  # 0.5 s old: past the 200 ms deadline
    station.step_until(station.t + 0.5)
    assert station.state().speed < 1e-3
    before = station.t
    assert station.skip_to(before - 1.0) == 0.0 and station.t == before
    with pytest.raises(InvalidCommandError):
        station.skip_to(math.nan)
    assert station.t == before
    # steps after a skip keep the clock on the control grid offset by the skip
    station.step()
    assert station.t == pytest.approx(before + 0.002)


@pytest.mark.parametrize(
    ("guidance", "speed"), [(5.0, 1.0), (-1.0, 1.0), (0.5, 3.0), (0.5, 0.0), (math.nan, 1.0),
                            (0.5, math.inf), ("1", 1.0), (True, 1.0)]
)
def test_assistance_outside_its_range_is_refused_by_the_station(guidance, speed):
    station = RobotStation()
    station.set_assistance(0.4, 1.2)
    with pytest.raises(InvalidCommandError, match="assistance refused"):
        station.set_assistance(guidance, speed)
    a = station.controller.assistance
    assert (a.guidance, a.speed) == (0.4, 1.2)


def test_path_guidance_holds_the_handle_near_the_path_against_the_intent():
    """Pushing straight off the path (forward, from a point of a left-right path): with full
    guidance the spring (400 N/m, at most 4 N) balances the 4 N intent 1 cm off the path."""
    free = RobotStation()
    guided = RobotStation()
    guided.set_assistance(1.0, 1.0)
    on_path = (float(free.position[0]), float(free.position[1]))
    guided.set_guide_point(on_path)
    drift = {}
    for name, station in (("free", free), ("guided", guided)):
        drive(station, 1, 1.5)
        drift[name] = float(station.position[1]) - on_path[1]
    assert drift["free"] > 0.08  # 0.075 m/s for 1.5 s
    assert 0.005 < drift["guided"] < 0.0115


def test_the_fastest_pass_still_keeps_the_tcp_speed_limit():
    station = RobotStation(StationConfig(controller=ControllerConfig(velocity_scale=0.5)))
    station.set_assistance(1.0, 1.5)  # 0.45 m/s wanted
    states = drive(station, 5, 0.5)
    assert max(s.speed for s in states) <= 0.25
