"""The arm's compliance under the contact (twin.world.TwinWorld.comply): it does what its config says."""

import numpy as np
import pytest

from twin.contact import ideal_contact_pose, nominal_trajectory
from twin.kinematics import forward_kinematics, jacobian
from twin.perturbation import PerturbationConfig, RobotNoiseConfig
from twin.world import T_FLANGE_S, TwinWorld

K = [1.3e4, 1.3e4, 8.1e3, 8.1e3, 8.1e3, 3.4e3, 3.4e3]


def _world(en01, T_err=None, **robot):
    plate, hm = en01
    robot.setdefault("teach_depth", False)
    pert = PerturbationConfig(robot=RobotNoiseConfig(repeatability_mm=0.0, encoder_noise_rad=0.0, **robot))
    w = TwinWorld(perturbation=pert, rng=np.random.default_rng(0))
    w.place_plate(plate, hm, T_err)
    return w


def test_jacobian_matches_finite_motion():
    q = np.array([0.1, 0.3, -0.2, 1.0, 0.1, 0.7, 0.2])
    J = jacobian(q, T_FLANGE_S)
    dq = np.array([1, -2, 0.5, 1, -1, 2, 0.3]) * 1e-5
    T0, T1 = forward_kinematics(q) @ T_FLANGE_S, forward_kinematics(q + dq) @ T_FLANGE_S
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], J[:3] @ dq, atol=2e-6)  # second order: ~5e-7 mm


def test_the_sensor_backs_off_and_slides_by_the_compliance_times_the_force(en01):
    plate, _ = en01
    rigid, soft = _world(en01), _world(en01, joint_stiffness_nm_per_rad=K)
    try:
        for extra in (0.0, 0.3):  # a good contact and one 0.3 mm too deep
            u = ideal_contact_pose(rigid.T_BP_actual, plate, 1, 3, rigid.contact, rigid.window)
            u[2] -= extra  # deeper along −z_B (the sensor points down)
            a, b = rigid.press(u), soft.press(u)
            # the soft arm's equilibrium: its force is the gel's at its deflected pose, below the rigid arm's
            assert 0 < b.frame.force_n < a.frame.force_n
            # and its displacement is C·w for that force (C = J K⁻¹ Jᵀ at the rigid joints)
            J = jacobian(b.q_measured, T_FLANGE_S)  # motor-side, noise-free encoders: the rigid contact's joints
            J[:3] /= 1000.0
            f = -a.T_BS_true[:3, 2]
            F, cop = soft.sensor.contact_force(soft.heightmap, b.T_PS_true)
            r = a.T_BS_true[:3, :3] @ np.array([*cop, 0.0]) / 1000.0
            # (the centre of pressure moves a little with the deflection: compare the translation at 5 %)
            w = F * np.concatenate([f, np.cross(r, f)])
            expected = (J @ np.diag(1 / np.array(K)) @ J.T @ w)[:3] * 1000.0
            moved = b.T_BS_true[:3, 3] - a.T_BS_true[:3, 3]
            np.testing.assert_allclose(moved, expected, rtol=0.05, atol=0.003)
            assert F == pytest.approx(b.frame.force_n, rel=0.02)
            # motor-side encoders: the measured pose is the rigid arm's, not the deflected one
            np.testing.assert_allclose(b.T_BS_measured[:3, 3], a.T_BS_measured[:3, 3], atol=1e-6)
            if extra:  # the arm gives: the force stays a fraction of the rigid arm's, the sensor slides ~0.15 mm
                assert b.frame.force_n < a.frame.force_n / 3
                assert np.linalg.norm(moved[:2]) > 0.1
    finally:
        rigid.close()
        soft.close()


def test_output_encoders_see_the_twist(en01):
    plate, _ = en01
    w = _world(en01, joint_stiffness_nm_per_rad=K, output_encoders=True)
    try:
        u = ideal_contact_pose(w.T_BP_actual, plate, 0, 2, w.contact, w.window)
        u[2] -= 0.1
        res = w.press(u)
        np.testing.assert_allclose(res.T_BS_measured[:3, 3], res.T_BS_true[:3, 3], atol=0.02)
    finally:
        w.close()


def test_the_taught_tool_gives_the_rigid_arms_contact_where_it_was_taught(en01):
    plate, _ = en01
    rigid, soft = _world(en01), _world(en01, joint_stiffness_nm_per_rad=K)
    taught = _world(en01, joint_stiffness_nm_per_rad=K, teach_depth=True)
    try:
        assert rigid.taught_depth_mm == soft.taught_depth_mm == 0.0
        # the arm gives ≈ 0.02 mm/N at a ≈ 2 N contact: the taught tool drives a few hundredths deeper
        assert 0.03 < taught.taught_depth_mm < 0.07
        k = len(nominal_trajectory(plate, 0, rigid.window)) // 2  # where the operator taught
        u = ideal_contact_pose(rigid.T_BP_actual, plate, 0, k, rigid.contact, rigid.window)
        a, b, c = rigid.press(u), soft.press(u), taught.press(u)
        depth = [r.T_PS_true[2, 3] for r in (a, b, c)]
        assert depth[0] - depth[1] > 0.02  # untaught: the compliant arm stops short of the rigid arm's contact
        assert abs(depth[2] - depth[0]) < 0.004  # taught: the same contact (to the teach's 2 µm and the servo)
        assert c.frame.force_n == pytest.approx(a.frame.force_n, rel=0.05)
        # the robot reports poses with the taught tool: a nominal command is reported where it was commanded
        np.testing.assert_allclose(c.T_BS_measured[:3, 3], a.T_BS_measured[:3, 3], atol=0.004)
        # and what the robot does not see: the arm's slide along the line under the contact force
        assert np.linalg.norm(c.T_BS_true[:2, 3] - c.T_BS_measured[:2, 3]) > 0.02
        # an over-deep command still meets the arm's give: deeper than taught, less force than rigid
        u[2] -= 0.3
        a, c = rigid.press(u), taught.press(u)
        assert c.frame.force_n < a.frame.force_n / 2
    finally:
        for w in (rigid, soft, taught):
            w.close()


def test_the_teach_is_per_plate_and_ignores_the_placement_error(en01):
    T_err = np.eye(4)
    T_err[2, 3] = 0.05  # the plate sits 0.05 mm off its nominal height
    a = _world(en01, joint_stiffness_nm_per_rad=K, teach_depth=True)
    b = _world(en01, T_err=T_err, joint_stiffness_nm_per_rad=K, teach_depth=True)
    try:
        assert a.taught_depth_mm == pytest.approx(b.taught_depth_mm, abs=1e-9)
        plate, hm = en01
        b.place_plate(plate, hm)  # the same plate again: taught once
        assert b.taught_depth_mm == pytest.approx(a.taught_depth_mm, abs=1e-9) and len(b._taught) == 1
    finally:
        a.close()
        b.close()


def test_stiffness_config_is_validated():
    with pytest.raises(ValueError, match="perturbation.robot.joint_stiffness_nm_per_rad"):
        RobotNoiseConfig(joint_stiffness_nm_per_rad=[1e4] * 6)
    with pytest.raises(ValueError, match="perturbation.robot.joint_stiffness_nm_per_rad"):
        RobotNoiseConfig(joint_stiffness_nm_per_rad=[1e4] * 6 + [-1.0])
