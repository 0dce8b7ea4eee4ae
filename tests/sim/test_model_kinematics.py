"""UR5 model: MuJoCo and Pinocchio agree; the Jacobian is right; the inverse is LU or DLS."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from myoreach_sim.kinematics import HandleKinematics, solve_joint_speeds
from myoreach_sim.ur5_model import (
    HANDLE_FRAME,
    HANDLE_LENGTH,
    N_JOINTS,
    build_mjcf,
    build_mujoco,
    ur5_urdf_path,
)


@pytest.fixture(scope="module")
def kin() -> HandleKinematics:
    return HandleKinematics()


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = build_mujoco()
    return model, mujoco.MjData(model)


def test_model_comes_from_the_installed_urdf(mj):
    model, _ = mj
    assert ur5_urdf_path().name == "ur5_robot.urdf"
    assert ur5_urdf_path().is_file()
    assert model.nq == N_JOINTS
    assert model.nu == 2 * N_JOINTS  # set-point servo + speed feedback per joint
    assert model.sensor("ft_force").dim[0] == 3
    assert model.sensor("ft_torque").dim[0] == 3
    # The URDF's 7 STL collision meshes are loaded (base + 6 links).
    assert model.nmesh == 7
    assert "stl" in build_mjcf()


def test_forward_kinematics_agree_to_a_micrometre(kin, mj):
    model, data = mj
    sid = model.site(HANDLE_FRAME).id
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, N_JOINTS)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        p, r = kin.pose(q)
        np.testing.assert_allclose(data.site_xpos[sid], p, atol=1e-6)
        np.testing.assert_allclose(data.site_xmat[sid].reshape(3, 3), r, atol=1e-9)


def test_handle_is_below_the_flange_along_tool_z(kin):
    q = np.array([0.3, -1.2, 1.5, -1.8, -1.57, 0.4])
    pin.framesForwardKinematics(kin.model, kin.data, q)
    tool0 = kin.data.oMf[kin.model.getFrameId("tool0")]
    p, _ = kin.pose(q)
    np.testing.assert_allclose(p - tool0.translation, HANDLE_LENGTH * tool0.rotation[:, 2])


def test_jacobian_matches_mujoco_jac_site(kin, mj):
    model, data = mj
    sid = model.site(HANDLE_FRAME).id
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, N_JOINTS)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jacp = np.zeros((3, model.nv))
        jacr = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, jacr, sid)
        jac = kin.jacobian(q)
        np.testing.assert_allclose(jac[:3], jacp, atol=1e-10)
        np.testing.assert_allclose(jac[3:], jacr, atol=1e-10)


def test_jacobian_matches_finite_differences(kin):
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, N_JOINTS)
        jac = kin.jacobian(q)
        _, r0 = kin.pose(q)
        for j in range(N_JOINTS):
            dq = np.zeros(N_JOINTS)
            dq[j] = h
            p_plus, r_plus = kin.pose(q + dq)
            p_minus, r_minus = kin.pose(q - dq)
            np.testing.assert_allclose((p_plus - p_minus) / (2 * h), jac[:3, j], atol=1e-7)
            omega = (pin.log3(r_plus @ r0.T) - pin.log3(r_minus @ r0.T)) / (2 * h)
            np.testing.assert_allclose(omega, jac[3:, j], atol=1e-7)


def test_lu_inverse_reproduces_the_twist(kin):
    q = np.array([-1.78, -1.27, 2.0, -2.3, -1.571, 0.2])
    jac = kin.jacobian(q)
    xi = np.array([0.05, -0.02, 0.01, 0.1, -0.2, 0.3])
    sol = solve_joint_speeds(jac, xi)
    assert not sol.damped
    np.testing.assert_allclose(sol.q_dot, np.linalg.solve(jac, xi), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.condition, np.linalg.cond(jac, 1), rtol=1e-6)


def test_damped_least_squares_near_a_wrist_singularity(kin):
    q = np.array([-1.78, -1.27, 2.0, -2.3, 0.0, 0.2])  # wrist 2 at 0: wrist 1 // wrist 3
    jac = kin.jacobian(q)
    assert np.linalg.cond(jac) > 1e10
    xi = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    sol = solve_joint_speeds(jac, xi, damping=0.02)
    assert sol.damped
    expected = jac.T @ np.linalg.solve(jac @ jac.T + 0.02**2 * np.eye(6), xi)
    np.testing.assert_allclose(sol.q_dot, expected, atol=1e-10)
    assert np.all(np.abs(sol.q_dot) < 10.0)  # bounded, unlike the exact inverse


def test_inverse_rejects_bad_input(kin):
    jac = kin.jacobian(np.zeros(6))
    with pytest.raises(ValueError, match="non-finite"):
        solve_joint_speeds(jac, np.array([np.nan, 0, 0, 0, 0, 0.0]))
    bad = jac.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        solve_joint_speeds(bad, np.zeros(6))
    singular = jac.copy()
    singular[:, 4] = singular[:, 3]
    with pytest.raises(ValueError, match="non-finite"):
        solve_joint_speeds(singular, np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="expected"):
        solve_joint_speeds(jac, np.zeros(3))


def test_ik_round_trip(kin):
    q0 = np.array([-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    target = np.array([0.1, -0.6, 0.05])
    rot = np.diag([-1.0, 1.0, -1.0])
    q = kin.inverse(target, rot, q0)
    p, r = kin.pose(q)
    np.testing.assert_allclose(p, target, atol=1e-9)
    np.testing.assert_allclose(r, rot, atol=1e-9)
