"""The paper's controller: virtual force, Eq. 15 blending, PD, orientation hold."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach_sim.controller import (
    ControllerConfig,
    ForceVelocityController,
    Mode,
    VirtualForceBlender,
)

R_UP = np.diag([-1.0, 1.0, -1.0])
P0 = np.array([0.0, -0.525, 0.05])


def make(mode: Mode = Mode.OPEN_LOOP, **kw) -> ForceVelocityController:
    return ForceVelocityController(ControllerConfig(**kw), mode, R_UP, 0.05)


def test_blender_follows_eq15():
    b = VirtualForceBlender(0.4)
    f1 = np.array([4.0, 0.0])
    f2 = np.array([0.0, 4.0])
    b.change(0.0)
    np.testing.assert_allclose(b(0.0, f1), [0.0, 0.0])
    np.testing.assert_allclose(b(0.1, f1), [1.0, 0.0])  # 0 * 0.3/0.4 + 4 * 0.1/0.4
    np.testing.assert_allclose(b(0.4, f1), f1)
    np.testing.assert_allclose(b(1.0, f1), f1)
    b.change(1.0)
    # F = F_last * T_remaining / T + F_next * T_passed / T at T_passed = 0.3 s
    np.testing.assert_allclose(b(1.3, f2), f1 * 0.1 / 0.4 + f2 * 0.3 / 0.4)
    np.testing.assert_allclose(b(1.5, f2), f2)
    with pytest.raises(ValueError):
        VirtualForceBlender(0.0)


def test_rest_gives_no_force_and_no_motion():
    c = make()
    twist = c.step(0.0, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(twist, np.zeros(6), atol=1e-12)


@pytest.mark.parametrize(("mode", "magnitude"), [(Mode.OPEN_LOOP, 4.0), (Mode.CLOSED_LOOP, 6.5)])
def test_steady_virtual_force_and_speed(mode, magnitude):
    c = make(mode)
    c.set_intent(0.0, 2, P0[:2], None)  # forward-right
    d = np.array([1.0, 1.0]) / np.sqrt(2.0)
    for k in range(300):  # 0.6 s > T: blend finished; target 30 mm ahead, still > 5 mm away
        twist = c.step(k * 0.002, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.virtual_force, magnitude * d, atol=1e-9)
    np.testing.assert_allclose(c.target, P0[:2] + 0.03 * d)
    # steady: derivative term 0, v = scale * Kp * F
    np.testing.assert_allclose(twist[:2], 0.125 * 0.15 * magnitude * d, atol=1e-9)
    assert np.linalg.norm(twist[:2]) == pytest.approx(0.075 if magnitude == 4.0 else 0.121875)


def test_pd_derivative_term_on_a_force_step():
    c = make(Mode.CLOSED_LOOP, force_deadband=0.0)
    c.step(0.0, P0, R_UP, np.zeros(3))
    twist = c.step(0.002, P0, R_UP, np.array([2.0, 0.0, 0.0]))
    # u = Kp F + Kd (F - F_prev) = 0.15*2 + 0.5*2 = 1.3; v = 0.125 * 1.3
    assert twist[0] == pytest.approx(0.125 * 1.3)
    twist = c.step(0.004, P0, R_UP, np.array([2.0, 0.0, 0.0]))
    assert twist[0] == pytest.approx(0.125 * 0.3)


def test_closed_loop_force_dead_band():
    c = make(Mode.CLOSED_LOOP)  # 0.3 N dead band
    c.step(0.0, P0, R_UP, np.array([0.2, -0.1, 0.0]))
    np.testing.assert_allclose(c.total_force, 0.0)
    c.step(0.002, P0, R_UP, np.array([3.0, 4.0, 0.0]))  # |F| 5 N -> 4.7 N, same direction
    np.testing.assert_allclose(c.total_force, [3.0 * 4.7 / 5.0, 4.0 * 4.7 / 5.0])


def test_open_loop_ignores_the_measured_force():
    c = make(Mode.OPEN_LOOP)
    twist = c.step(0.0, P0, R_UP, np.array([5.0, 5.0, 0.0]))
    np.testing.assert_allclose(twist[:2], 0.0)


def test_force_tapers_at_the_target_point():
    c = make()
    c.set_intent(0.0, 3, P0[:2], None)  # right
    at = P0.copy()
    at[0] += 0.03 - 0.0025  # 2.5 mm before the target: half force
    for k in range(250):
        c.step(k * 0.002, at, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.virtual_force, [2.0, 0.0], atol=1e-9)


def test_proportional_option_scales_with_intensity():
    for proportional, expected in ((False, 4.0), (True, 4.0 * 0.25 / 0.5)):
        c = make(proportional=proportional)
        c.set_intent(0.0, 1, P0[:2], 0.25)
        for k in range(250):
            c.step(k * 0.002, P0, R_UP, np.zeros(3))
        assert c.virtual_force[1] == pytest.approx(expected)
    c = make(proportional=True)
    c.set_intent(0.0, 1, P0[:2], 10.0)  # capped at intensity_gain_max = 2
    for k in range(250):
        c.step(k * 0.002, P0, R_UP, np.zeros(3))
    assert c.virtual_force[1] == pytest.approx(8.0)


def test_torque_channel_turns_back_to_upright():
    c = make()
    angle = 0.05
    rz = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    c.step(0.0, P0, rz @ R_UP, np.zeros(3))
    twist = c.step(0.002, P0, rz @ R_UP, np.zeros(3))
    # virtual torque 20 N m/rad * (-0.05 rad) about z, PD steady part Kp * torque
    assert twist[5] == pytest.approx(-0.15 * 20.0 * angle, rel=1e-6)
    np.testing.assert_allclose(twist[3:5], 0.0, atol=1e-12)
    low = P0 - np.array([0.0, 0.0, 0.01])
    assert c.step(0.004, low, R_UP, np.zeros(3))[2] == pytest.approx(4.0 * 0.01)


def test_path_guidance_is_a_capped_spring_toward_the_guide_point():
    c = make()
    c.set_assistance(0.5, 1.0)  # 0.5 * 400 N/m = 200 N/m
    c.set_guide_point((float(P0[0]), float(P0[1]) + 0.01))  # 10 mm ahead (+y)
    twist = c.step(0.0, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.guidance_force, [0.0, 2.0], atol=1e-12)
    # first step: Kp F + Kd (F - 0) = (0.15 + 0.5) * 2 N, times 0.125 m/s per N
    np.testing.assert_allclose(twist[:2], [0.0, 0.125 * 0.65 * 2.0], atol=1e-12)
    c.set_assistance(1.0, 1.0)
    c.set_guide_point((float(P0[0]) - 0.03, float(P0[1])))  # 30 mm: 12 N, capped at 4 N
    c.step(0.002, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.guidance_force, [-4.0, 0.0], atol=1e-12)
    c.set_guide_point(None)
    twist = c.step(0.004, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.guidance_force, [0.0, 0.0])
    c.reset()  # a stop forgets the guide point
    assert c.guide_point is None


@pytest.mark.parametrize("speed", [0.5, 1.5])
def test_speed_factor_scales_the_intent_force(speed):
    c = make()
    c.set_assistance(0.0, speed)
    c.set_intent(0.0, 1, P0[:2], None)  # forward
    for k in range(300):
        twist = c.step(k * 0.002, P0, R_UP, np.zeros(3))
    np.testing.assert_allclose(c.virtual_force, [0.0, 4.0 * speed], atol=1e-9)
    assert np.linalg.norm(twist[:2]) == pytest.approx(0.075 * speed)


@pytest.mark.parametrize(
    ("guidance", "speed"), [(1.01, 1.0), (-0.1, 1.0), (0.5, 1.6), (0.5, 0.4),
                            (float("nan"), 1.0), (0.5, float("inf"))]
)
def test_assistance_outside_its_range_is_refused_and_changes_nothing(guidance, speed):
    c = make()
    c.set_assistance(0.2, 1.1)
    with pytest.raises(ValueError):
        c.set_assistance(guidance, speed)
    assert (c.assistance.guidance, c.assistance.speed) == (0.2, 1.1)
