"""The arm model: muscle parameters from the literature, moment-arm signs, dynamics, IK."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.arm_model import MUSCLE_L0, MUSCLE_NAMES, ArmModel, ArmModelError
from myoreach.patient.ik import ArmPlacement, solve_hand_posture
from myoreach.tasks.workspace import DEFAULT_WORKSPACE

DEG = np.pi / 180

# Holzbaur et al. 2005, Table 2, compartments summed (the value each actuator must carry)
HOLZBAUR_F0 = {
    "latissimus_dorsi": 389.1 + 389.1 + 281.7,
    "supraspinatus": 487.8,
    "infraspinatus": 1210.8,
    "triceps_brachii": 798.5,  # long head; the lateral and medial heads are apart
    "biceps_brachii": 624.3 + 435.6,
    "anterior_deltoid": 1142.6,
    "posterior_deltoid": 259.9,
    "pectoralis_major": 364.4 + 515.4 + 390.6,
    "brachialis": 987.3,
    "brachioradialis": 261.3,
    "middle_deltoid": 1142.6,
    # acting on the shoulder, not recorded
    "subscapularis": 1377.8,
    "teres_major": 425.4,
    "teres_minor": 354.3,
    "triceps_lateral_medial": 624.3 + 624.3,
}

ABD, FLEX, ROT, ELB = 0, 1, 2, 3


def test_muscles_are_the_channels_with_literature_forces_and_fibre_lengths(arm: ArmModel) -> None:
    assert arm.n_channels == len(CHANNEL_NAMES) == 11
    assert MUSCLE_NAMES[:11] == CHANNEL_NAMES and arm.n_muscles == len(MUSCLE_NAMES) == 15
    np.testing.assert_allclose(
        arm.max_isometric_force, [HOLZBAUR_F0[n] for n in MUSCLE_NAMES], atol=0.05
    )
    np.testing.assert_allclose(
        arm.optimal_fibre_length, [MUSCLE_L0[n] for n in MUSCLE_NAMES], rtol=1e-9
    )


def _ma(arm: ArmModel, muscle: str, q_deg: tuple[float, float, float, float]) -> np.ndarray:
    return arm.moment_arms(np.array(q_deg) * DEG)[MUSCLE_NAMES.index(muscle)]


@pytest.mark.parametrize("q", [(0, 0, 0, 0), (0, 30, 10, 90), (45, 0, 0, 45)])
def test_moment_arm_signs_match_anatomy(
    arm: ArmModel, q: tuple[float, float, float, float]
) -> None:
    assert _ma(arm, "middle_deltoid", q)[ABD] > 0.01  # abductor
    assert _ma(arm, "supraspinatus", q)[ABD] > 0.005
    assert _ma(arm, "pectoralis_major", q)[ABD] < 0  # adductor
    assert _ma(arm, "latissimus_dorsi", q)[ABD] < 0
    assert _ma(arm, "latissimus_dorsi", q)[FLEX] < 0  # extensor
    assert _ma(arm, "anterior_deltoid", q)[FLEX] > 0.01  # flexor
    assert _ma(arm, "posterior_deltoid", q)[FLEX] < 0  # extensor
    assert _ma(arm, "infraspinatus", q)[ROT] < 0  # external rotator
    assert _ma(arm, "triceps_brachii", q)[ELB] < -0.01  # elbow extensor
    for flexor in ("biceps_brachii", "brachialis", "brachioradialis"):
        assert _ma(arm, flexor, q)[ELB] > 0.005
    # unrecorded: subscapularis and teres major rotate internally, teres minor externally;
    # teres major adducts and extends
    assert _ma(arm, "subscapularis", q)[ROT] > 0.01
    assert _ma(arm, "teres_major", q)[ROT] > 0.005
    assert _ma(arm, "teres_minor", q)[ROT] < -0.01
    assert _ma(arm, "teres_major", q)[ABD] < 0 and _ma(arm, "teres_major", q)[FLEX] < 0
    # the triceps long head crosses the shoulder behind it (extensor); the other heads do not
    assert _ma(arm, "triceps_brachii", q)[FLEX] < -0.01
    np.testing.assert_allclose(_ma(arm, "triceps_lateral_medial", q)[:3], 0.0, atol=1e-12)
    assert _ma(arm, "triceps_lateral_medial", q)[ELB] < -0.01


def test_triceps_channel_records_its_three_heads_by_force_share(arm: ArmModel) -> None:
    mix = arm.channel_matrix
    assert mix.shape == (11, 15)
    np.testing.assert_allclose(mix.sum(axis=1), 1.0)
    tri = CHANNEL_NAMES.index("triceps_brachii")
    f0 = arm.max_isometric_force
    long_head, lat_med = tri, MUSCLE_NAMES.index("triceps_lateral_medial")
    assert mix[tri, long_head] == pytest.approx(f0[long_head] / (f0[long_head] + f0[lat_med]))
    assert mix[tri, lat_med] == pytest.approx(1248.6 / 2047.1)
    others = [c for c in range(11) if c != tri]
    np.testing.assert_array_equal(mix[others][:, others], np.eye(10))


@pytest.mark.parametrize("abd", [0, 30, 60, 90])
def test_abduction_levers_follow_the_literature(arm: ArmModel, abd: float) -> None:
    # Otis et al. 1994 / Liu et al. 1997: supraspinatus ~2-3 cm throughout 0-90 deg; middle
    # deltoid small at 0 deg (~1.5-2 cm), rising to ~3-3.5 cm by 60-90 deg
    q = (abd, 0, 0, 0)
    assert 0.02 <= _ma(arm, "supraspinatus", q)[ABD] <= 0.03
    assert (0.015 if abd == 0 else 0.028) <= _ma(arm, "middle_deltoid", q)[ABD] <= 0.037
    for shoulder_only in ("middle_deltoid", "supraspinatus", "pectoralis_major"):
        assert _ma(arm, shoulder_only, q)[ELB] == pytest.approx(0.0, abs=1e-12)


def test_elbow_flexor_moment_arms_grow_toward_90_degrees(arm: ArmModel) -> None:
    for m in ("biceps_brachii", "brachialis", "brachioradialis"):
        assert _ma(arm, m, (0, 0, 0, 90))[ELB] > 1.5 * _ma(arm, m, (0, 0, 0, 0))[ELB]
    # brachioradialis has the longest lever at 90 deg (Murray et al. 1995: ~6-7 cm)
    assert 0.05 < _ma(arm, "brachioradialis", (0, 0, 0, 90))[ELB] < 0.09


def test_moment_arms_equal_minus_length_derivative(arm: ArmModel) -> None:
    q = np.array([20, 35, 15, 80]) * DEG
    h = 1e-6
    fd = np.column_stack(
        [
            -(arm.tendon_lengths(q + h * e) - arm.tendon_lengths(q - h * e)) / (2 * h)
            for e in np.eye(4)
        ]
    )
    np.testing.assert_allclose(arm.moment_arms(q), fd, atol=1e-7)


def test_gravity_torque_at_90_degrees_abduction_matches_hand_computation(arm: ArmModel) -> None:
    q = np.array([90, 0, 0, 0]) * DEG
    tau = arm.inverse_dynamics(q, np.zeros(4), np.zeros(4), load_kg=5.0)
    g = 9.81
    # segment masses x horizontal distance of their centres of mass from the shoulder
    expected = g * (2.03 * 0.13 + 1.22 * (0.29 + 0.12) + 0.46 * (0.55 + 0.06) + 5.0 * 0.62)
    assert tau[ABD] == pytest.approx(expected, rel=1e-6)
    no_load = arm.inverse_dynamics(q, np.zeros(4), np.zeros(4), load_kg=0.0)
    assert tau[ABD] - no_load[ABD] == pytest.approx(g * 5.0 * 0.62, rel=1e-4)


def _workspace_grid(n_x: int = 7, n_y: int = 4) -> list[tuple[float, float]]:
    ws = DEFAULT_WORKSPACE
    xs = np.linspace(ws.lower[0], ws.upper[0], n_x)
    ys = np.linspace(ws.lower[1], ws.upper[1], n_y)
    return [(float(x), float(y)) for x in xs for y in ys]


def test_ik_reaches_every_point_of_the_workspace_with_the_hand_on_target(arm: ArmModel) -> None:
    pl = ArmPlacement()
    for xy in _workspace_grid():  # corners and edges included
        post = solve_hand_posture(arm, xy, pl)
        assert post.position_error < 1e-3, xy
        # recompute the grip independently: trunk pose, then the arm's forward kinematics
        rot, shoulder = pl.trunk(post.lean, post.twist)
        grip_robot = np.array((*pl.shoulder_xy, 0.0)) + shoulder + rot @ arm.hand_position(post.q)
        np.testing.assert_allclose(grip_robot, [xy[0], xy[1], -pl.hand_drop], atol=1e-3)
        assert np.all(post.q >= arm.joint_range[:, 0] - 1e-9)
        assert np.all(post.q <= arm.joint_range[:, 1] + 1e-9)
        assert 0.0 <= post.lean <= np.deg2rad(pl.max_lean_deg) + 1e-9
        assert abs(post.twist) <= np.deg2rad(pl.max_twist_deg) + 1e-9


def test_trunk_only_moves_for_far_points_and_forearm_rises_to_the_hand(arm: ArmModel) -> None:
    pl = ArmPlacement()
    centre = solve_hand_posture(arm, (0.0, -0.525), pl)
    far_left = solve_hand_posture(arm, (-0.3, -0.375), pl)
    assert abs(centre.lean) < np.deg2rad(2) and abs(centre.twist) < np.deg2rad(3)
    # reaching across the body to the far corner: lean forward and turn the right shoulder in
    assert far_left.lean > np.deg2rad(5) and far_left.twist > np.deg2rad(5)
    # without the trunk the corner is out of the arm's reach (0.62 m from GH to grip)
    assert np.linalg.norm(pl.handle_point((-0.3, -0.375))) > 0.62
    for xy in [(-0.2, -0.525), (0.0, -0.525), (0.2, -0.525)]:
        post = solve_hand_posture(arm, xy, pl)
        forearm = post.R_seat_model @ arm.forearm_direction(post.q)
        # elbow below the hand, forearm inclined up on the plate (target 15 deg, a soft goal)
        assert 8.0 < np.rad2deg(np.arcsin(forearm[2])) < 25.0
        # upper arm hanging near the side, a little forward; elbow bent about a right angle
        abd, flex, _, elbow = np.rad2deg(post.q)
        assert -5.0 < abd < 25.0 and 0.0 < flex < 45.0 and 80.0 < elbow < 120.0


def test_trunk_pose_matches_hand_computation() -> None:
    pl = ArmPlacement(shoulder_width=0.17, hip_to_shoulder=0.55)
    rot, shoulder = pl.trunk(np.deg2rad(20), 0.0)
    # forward lean about the hips: the shoulder moves forward H sin and down H (1 - cos)
    np.testing.assert_allclose(
        shoulder, [0.0, 0.55 * np.sin(np.deg2rad(20)), -0.55 * (1 - np.cos(np.deg2rad(20)))]
    )
    rot, shoulder = pl.trunk(0.0, np.deg2rad(30))
    # turning left about the trunk axis brings the right shoulder forward and medially
    np.testing.assert_allclose(shoulder, [0.17 * (np.cos(np.pi / 6) - 1), 0.17 * 0.5, 0.0])
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)


def test_bad_input_is_refused(arm: ArmModel) -> None:
    with pytest.raises(ArmModelError):
        arm.moment_arms(np.zeros(3))
    with pytest.raises(ArmModelError):
        arm.hand_position(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ArmModelError):
        arm.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), load_kg=-1.0)
    with pytest.raises(ArmModelError):
        solve_hand_posture(arm, (0.0, float("inf")))


def test_posture_changes_smoothly_over_the_workspace(arm: ArmModel) -> None:
    # no branch flips between neighbouring nodes (0.1 m apart): the activation grid
    # interpolates between them, so a flip would blend two unrelated muscle patterns
    pts = _workspace_grid()
    q = np.array([np.rad2deg(solve_hand_posture(arm, xy).q) for xy in pts]).reshape(7, 4, 4)
    assert np.abs(np.diff(q, axis=0)).max() < 35.0
    assert np.abs(np.diff(q, axis=1)).max() < 35.0
