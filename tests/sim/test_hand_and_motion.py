"""Simulated hand and the arm's motion as MuJoCo sees it."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import scipy.signal

from myoreach_sim.controller import Mode
from myoreach_sim.hand import HandConfig, SimulatedHand
from myoreach_sim.station import HANDLE_ROTATION, RobotStation, StationConfig
from myoreach_sim.ur5_model import HANDLE_FRAME


def test_hand_force_against_a_fixed_handle_matches_the_analytic_response():
    cfg = HandConfig(stiffness=300.0, damping=5.0, preferred_speed=0.08, follow_gain=5.0)
    hand = SimulatedHand(cfg)
    p = np.array([0.0, -0.525])
    hand.grip(p)
    hand.set_direction(np.array([0.0, 1.0]))
    dt = 1e-4
    for _ in range(10_000):  # 1 s
        force = hand.step(dt, p, np.zeros(2))
    # dh/dt = v d - g (h - p): h - p = v/g (1 - e^-gt) d; F = k (h - p) + b dh/dt
    t = 1.0
    decay = math.exp(-cfg.follow_gain * t)
    expected = cfg.stiffness * cfg.preferred_speed / cfg.follow_gain * (1 - decay)
    expected += cfg.damping * cfg.preferred_speed * decay
    assert force[1] == pytest.approx(expected, rel=1e-3)
    assert force[0] == 0.0
    hand.release()
    assert np.all(hand.step(dt, p, np.zeros(2)) == 0.0)


def test_state_velocity_is_mujocos_site_velocity():
    station = RobotStation()
    for k in range(300):
        if k % 12 == 0:
            station.submit_intent(2, station.t)
        station.step()
    station.control()  # refresh the sensed pose / velocity at the current state
    mujoco.mj_forward(station.model, station.data)  # cvel of the current state
    m, d = station.model, station.data
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site(HANDLE_FRAME).id, vel, 0)
    np.testing.assert_allclose(station.velocity, vel[3:], atol=1e-9)
    np.testing.assert_allclose(station.position, station.grip_position(), atol=1e-12)
    assert np.linalg.norm(vel[3:5]) == pytest.approx(0.075, rel=0.03)


def test_handle_stays_upright_and_level_while_moving_in_closed_loop():
    station = RobotStation(StationConfig(mode=Mode.CLOSED_LOOP))
    worst_angle = 0.0
    worst_dz = 0.0
    z0 = station.position[2]
    for k in range(1000):  # 2 s, with the hand pushing forward-left
        if k % 12 == 0:
            station.submit_intent(8, station.t)
            station.set_patient_direction(np.array([-1.0, 1.0]) / math.sqrt(2.0))
        station.step()
        angle = np.linalg.norm(pin.log3(HANDLE_ROTATION @ station.rotation.T))
        worst_angle = max(worst_angle, float(angle))
        worst_dz = max(worst_dz, abs(station.position[2] - z0))
    assert station.state().speed > 0.05
    assert worst_angle < np.deg2rad(0.5)
    assert worst_dz < 1e-3


def test_ft_filter_follows_scipys_butterworth_step_response():
    station = RobotStation(StationConfig(ft_noise=0.0))
    station.estop()  # arm held still: the raw reading is (nearly) a clean 3 N step
    station.step_until(0.2)
    station.apply_external_force(np.array([3.0, 0.0, 0.0]), 1.0)
    fx = []
    for _ in range(40):
        station.step()
        fx.append(station.force[0])
    b, a = scipy.signal.butter(1, 30.0, fs=500.0)
    expected = scipy.signal.lfilter(b, a, 3.0 * np.r_[0.0, np.ones(39)])
    np.testing.assert_allclose(fx, expected, atol=0.15)
    assert fx[-1] == pytest.approx(3.0, abs=0.02)
