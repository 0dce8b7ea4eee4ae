"""Static optimisation: exactness against an independent solver, and the anatomy it produces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.activation_grid import ActivationGrid, GridSpec
from myoreach.patient.arm_model import ArmModel, ArmModelError
from myoreach.patient.ik import ArmPlacement, solve_hand_posture
from myoreach.patient.movements import MOVEMENTS, simulate_movement
from myoreach.patient.static_opt import (
    activations_for_torque,
    isometric_torque,
    solve_activations,
)

M = {n: i for i, n in enumerate(CHANNEL_NAMES)}
CENTRE = (0.0, -0.525)


def test_matches_an_independent_constrained_solver(arm: ArmModel) -> None:
    q = solve_hand_posture(arm, CENTRE).q
    moment = arm.moment_arms(q)
    active, passive = arm.muscle_forces(q)
    tau = isometric_torque(arm, q, np.array([6.0, 12.0]))
    ours = solve_activations(moment, active, passive, tau)
    a_mat = moment.T * active
    n = arm.n_muscles  # 11 channel actuators + 4 extra
    ref = minimize(
        lambda a: a @ a,
        np.full(n, 0.1),
        jac=lambda a: 2 * a,
        bounds=[(0.0, 1.0)] * n,
        constraints=[{"type": "eq", "fun": lambda a: a_mat @ a - tau, "jac": lambda a: a_mat}],
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert ref.success
    np.testing.assert_allclose(ours.activation, ref.x, atol=2e-3)
    split = solve_activations(moment, active, passive, tau, channel_matrix=arm.channel_matrix)
    np.testing.assert_allclose(split.activation, arm.channel_matrix @ ours.activation)
    np.testing.assert_allclose(split.extra, ours.activation[11:])
    assert ours.torque_error < 0.02
    assert np.all(np.abs(ours.reserve) < 0.05)


def test_zero_torque_needs_no_activation_and_activation_scales_with_force(arm: ArmModel) -> None:
    q = solve_hand_posture(arm, CENTRE).q
    assert np.allclose(activations_for_torque(arm, q, np.zeros(4)).activation, 0.0, atol=1e-9)
    f = np.array([-4.0, 7.0])
    a1 = activations_for_torque(arm, q, isometric_torque(arm, q, f)).activation
    a2 = activations_for_torque(arm, q, isometric_torque(arm, q, 2 * f)).activation
    np.testing.assert_allclose(a2, 2 * a1, atol=2e-3)


def test_bad_torque_is_refused(arm: ArmModel) -> None:
    q = solve_hand_posture(arm, CENTRE).q
    with pytest.raises(ArmModelError):
        activations_for_torque(arm, q, np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ArmModelError):
        isometric_torque(arm, q, np.zeros(3))


def test_grid_interpolation_matches_direct_solution_between_nodes(
    arm: ArmModel, grid: ActivationGrid
) -> None:
    xy, f = (0.05, -0.5), np.array([7.0, -12.0])
    q = solve_hand_posture(arm, xy).q
    direct = activations_for_torque(arm, q, isometric_torque(arm, q, f)).activation
    np.testing.assert_allclose(grid.activations([xy], [f])[0], direct, atol=0.02)
    assert np.allclose(grid.activations([xy], [[0.0, 0.0]]), 0.0)


# --- anatomy, checked the way a physiologist would --------------------------------------


@pytest.fixture(scope="module")
def movements(arm: ArmModel) -> dict[str, dict[str, float]]:
    return {m: simulate_movement(arm, m, 5.0, dt=0.05).mean_activation() for m in MOVEMENTS}


def test_abduction_is_carried_by_middle_deltoid_and_supraspinatus(
    movements: dict[str, dict[str, float]],
) -> None:
    a = movements["shoulder-abduction"]
    assert max(a, key=lambda k: a[k]) == "middle_deltoid"
    # supraspinatus carries a steady share of abduction torque (about a third to a half in
    # nerve-block and EMG studies): its mean activation is a substantial fraction of the
    # middle deltoid's (docs/virtual_patient.md)
    assert a["supraspinatus"] >= 0.3 * a["middle_deltoid"]
    assert a["middle_deltoid"] + a["supraspinatus"] > 0.6 * sum(a.values())
    # the abductors outwork the elbow muscles, which have nothing to do
    for elbow in ("triceps_brachii", "brachialis", "brachioradialis", "biceps_brachii"):
        assert a["supraspinatus"] > a[elbow] + 0.01
        assert a["middle_deltoid"] > 5 * a[elbow] + 0.1


def test_elbow_flexion_is_carried_by_biceps_brachialis_brachioradialis(
    movements: dict[str, dict[str, float]],
) -> None:
    a = movements["elbow-flexion"]
    assert max(a, key=lambda k: a[k]) == "biceps_brachii"
    flexors = a["biceps_brachii"] + a["brachialis"] + a["brachioradialis"]
    assert flexors > 0.5 * sum(a.values())
    assert a["triceps_brachii"] < 0.02


def test_shoulder_flexion_is_led_by_anterior_deltoid(
    movements: dict[str, dict[str, float]],
) -> None:
    a = movements["shoulder-flexion"]
    assert max(a, key=lambda k: a[k]) == "anterior_deltoid"
    # shoulder extensors stay quiet while the arm is raised forward against gravity
    assert a["latissimus_dorsi"] < 0.02 and a["posterior_deltoid"] < 0.05


def test_movement_timing_follows_the_paper(arm: ArmModel) -> None:
    res = simulate_movement(arm, "shoulder-abduction", 5.0, dt=0.05)
    assert res.t[-1] == pytest.approx(9.0)
    k = int(np.argmax(res.q[:, 0]))
    assert res.t[k] == pytest.approx(7.0, abs=0.06)
    assert np.rad2deg(res.q[k, 0]) == pytest.approx(90.0, abs=0.1)
    # hanging arm: nothing to do; arm out at 90 deg with 5 kg: the deltoid works hard
    assert np.all(res.activation[res.t < 1.9, M["middle_deltoid"]] < 0.01)
    assert res.activation[k, M["middle_deltoid"]] > 0.5
    with pytest.raises(ArmModelError):
        simulate_movement(arm, "jumping-jacks")


def test_pushing_away_vs_pulling_back(grid: ActivationGrid) -> None:
    push = grid.activations([CENTRE], [[0.0, 20.0]])[0]
    pull = grid.activations([CENTRE], [[0.0, -20.0]])[0]
    assert push[M["triceps_brachii"]] > pull[M["triceps_brachii"]] + 0.1
    assert push[M["anterior_deltoid"]] > pull[M["anterior_deltoid"]] + 0.02
    assert pull[M["posterior_deltoid"]] > push[M["posterior_deltoid"]] + 0.02
    assert pull[M["latissimus_dorsi"]] > push[M["latissimus_dorsi"]] + 0.05
    # the elbow sits below the hand: a pull flexes the elbow, a push extends it. Brachialis
    # takes most of it (minimum-effort sharing penalises the biceps, whose long head flexes
    # the shoulder while a pull needs shoulder extension), but the biceps joins in
    assert pull[M["biceps_brachii"]] > push[M["biceps_brachii"]] + 0.01
    elbow_flexors = [M["biceps_brachii"], M["brachialis"], M["brachioradialis"]]
    assert pull[elbow_flexors].sum() > push[elbow_flexors].sum() + 0.05


@pytest.mark.parametrize("region_x", [-0.2, 0.0, 0.2])
def test_push_pull_pattern_holds_in_every_region(grid: ActivationGrid, region_x: float) -> None:
    xy = (region_x, -0.525)
    push = grid.activations([xy], [[0.0, 20.0]])[0]
    pull = grid.activations([xy], [[0.0, -20.0]])[0]
    assert push[M["triceps_brachii"]] > pull[M["triceps_brachii"]] + 0.1
    assert push[M["anterior_deltoid"]] > pull[M["anterior_deltoid"]] + 0.005
    for m in ("biceps_brachii", "brachialis", "brachioradialis", "latissimus_dorsi"):
        assert pull[M[m]] > push[M[m]] + 0.005, m
    assert pull[M["posterior_deltoid"]] >= push[M["posterior_deltoid"]]


def test_grid_cache_round_trips_and_rejects_a_stale_file(
    grid: ActivationGrid, tmp_path: Path
) -> None:
    path = tmp_path / "grid.npz"
    grid.save(path)
    again = ActivationGrid.load_or_build(path)
    np.testing.assert_array_equal(again.table, grid.table)
    # a cache written for another model / grid must not be reused
    np.savez(path, table=np.zeros_like(grid.table), fingerprint=np.str_("stale"))
    rebuilt = ActivationGrid.load_or_build(path, spec=GridSpec(xs=(0.0,), ys=(-0.525,)))
    assert rebuilt.table.shape[:2] == (1, 1) and rebuilt.table.max() > 0.05
    # a one-node grid holds its node's activations everywhere (both interpolation paths)
    f = [[0.0, 12.5]]
    node = rebuilt.table[0, 0, 0, 0]
    np.testing.assert_allclose(rebuilt.activations([(0.1, -0.4)], f)[0], node, atol=1e-12)
    two = rebuilt.activations([(0.1, -0.4), (-0.2, -0.6)], f * 2)
    np.testing.assert_allclose(two, [node, node], atol=1e-12)
    with np.load(path) as z:
        assert str(z["fingerprint"]) == rebuilt.fingerprint()


def test_single_position_fast_path_equals_general_interpolation(grid: ActivationGrid) -> None:
    rng = np.random.default_rng(1)
    f = rng.normal(0.0, 12.0, (50, 2))
    same = grid.activations(np.tile([0.07, -0.49], (50, 1)), f)
    # a second, different position forces the general path; compare the common rows
    mixed = grid.activations(
        np.vstack([np.tile([0.07, -0.49], (50, 1)), [[0.2, -0.6]]]), np.vstack([f, [[1.0, 1.0]]])
    )
    np.testing.assert_allclose(same, mixed[:50], atol=1e-12)


def test_left_arm_is_the_mirror_image_of_the_right(grid: ActivationGrid) -> None:
    left = grid.for_side("left")
    xy, f = np.array([0.12, -0.5]), np.array([6.0, 9.0])
    flip = np.array([-1.0, 1.0])
    np.testing.assert_allclose(
        left.activations([xy], [f]), grid.activations([xy * flip], [f * flip]), atol=1e-12
    )
    # pushing right (toward the midline) with the left arm is adduction work, like pushing
    # left with the right arm (pectoralis major, anterior deltoid)
    push_right = left.activations([[0.0, -0.525]], [[15.0, 0.0]])[0]
    push_left = grid.activations([[0.0, -0.525]], [[-15.0, 0.0]])[0]
    np.testing.assert_allclose(push_right, push_left, atol=1e-12)
    assert push_right[M["pectoralis_major"]] > 0.03
    with pytest.raises(ArmModelError):
        ArmPlacement(side="middle")  # type: ignore[arg-type]


def test_live_sensor_cache_is_checked_and_a_bare_old_table_rebuilt(
    grid: ActivationGrid, tmp_path: Path
) -> None:
    from myoreach.live.virtual_source import load_or_build_grid

    cache = tmp_path / "cache" / "activation_grid.npy"
    cache.parent.mkdir()
    np.save(cache, np.zeros_like(grid.table))  # the old format: the table alone, no fingerprint
    live = load_or_build_grid(cache)
    np.testing.assert_allclose(live.table, grid.table, atol=1e-9)
    with np.load(cache) as z:  # rewritten with the current model's fingerprint
        assert str(z["fingerprint"]) == grid.fingerprint()
    np.testing.assert_array_equal(load_or_build_grid(cache).table, live.table)


def test_fingerprint_covers_the_model_code(grid: ActivationGrid) -> None:
    from myoreach.patient import activation_grid as ag

    text = ag.model_source_text()
    assert "MUSCLE_OPTIMUM_POSTURE_DEG" in text and "def solve_hand_posture" in text
    assert "<mujoco" in text and "def solve_activations" in text
    # a different seat (placement) or grid is another table
    base = ag.grid_fingerprint(GridSpec(), ArmPlacement())
    assert ag.grid_fingerprint(GridSpec(), ArmPlacement(hand_drop=0.2)) != base
    assert ag.grid_fingerprint(GridSpec(n_angles=12), ArmPlacement()) != base
    assert grid.fingerprint() == base


def test_unrecorded_rotator_cuff_carries_humeral_rotation(arm: ArmModel) -> None:
    q = solve_hand_posture(arm, CENTRE).q
    internal = activations_for_torque(arm, q, np.array([0.0, 0.0, 3.0, 0.0]))
    external = activations_for_torque(arm, q, np.array([0.0, 0.0, -3.0, 0.0]))
    assert internal.activation.shape == (11,) and internal.extra.shape == (4,)
    subsc, tmin = 0, 2  # EXTRA_MUSCLES order
    assert internal.extra[subsc] > 2 * max(internal.activation)
    assert internal.extra[tmin] == 0.0
    # external rotation is shared by infraspinatus and teres minor, not subscapularis
    assert external.extra[tmin] > 0.02 and external.activation[M["infraspinatus"]] > 0.02
    assert external.extra[subsc] == 0.0
