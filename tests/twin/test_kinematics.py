import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from twin.kinematics import forward_kinematics, matrix_to_pose, pose_delta, pose_to_matrix, rotation_of
from twin.world import T_FLANGE_S, TCP_LINK, TwinWorld


def test_mdh_home_pose_matches_the_vendor_value():
    T = forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [206.0, 0.0, 120.5], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)  # flange points down


def test_urdf_matches_the_official_mdh_table_over_random_configurations():
    with TwinWorld() as w:
        rng = np.random.default_rng(3)
        worst = 0.0
        for _ in range(50):
            q = rng.uniform(-2.0, 2.0, 7)
            q[3] = rng.uniform(-0.19, 3.9)
            q[5] = rng.uniform(-1.69, 3.14)
            w._set_joints(q)
            s = pb.getLinkState(w.robot, 6, computeForwardKinematics=True, physicsClientId=w.client)
            worst = max(worst, np.abs(np.array(s[4]) * 1000 - forward_kinematics(q)[:3, 3]).max())
            tcp = w.tcp_pose()
            np.testing.assert_allclose(tcp, forward_kinematics(q) @ T_FLANGE_S, atol=1e-4)
        assert worst <= 0.01  # mm
        assert TCP_LINK == 9


def test_pose_round_trip_and_wrapped_deltas():
    u = np.array([400.0, -20.0, 5.0, 179.5, 0.7, -12.0])
    np.testing.assert_allclose(matrix_to_pose(pose_to_matrix(u)), u, atol=1e-9)
    d = pose_delta([0, 0, 0, 179.0, 0, 0], [0, 0, 0, -179.0, 0, 0])
    assert d[3] == pytest.approx(2.0)


def test_rotation_of_is_scipys_from_matrix_bit_for_bit():
    """The fast path gives scipy's quaternion exactly; other matrices get scipy's orthogonalisation or error."""
    rng = np.random.default_rng(5)
    for k in range(400):
        if k % 2:
            R = forward_kinematics(rng.uniform(-3, 3, 7))[:3, :3] @ pose_to_matrix(
                np.r_[0, 0, 0, rng.uniform(-180, 180, 3)])[:3, :3]
        else:
            R = Rotation.random(rng=rng).as_matrix()
        assert np.array_equal(rotation_of(R).as_quat(), Rotation.from_matrix(R).as_quat())
    skewed = R @ np.diag([1.0, 1.0 + 1e-6, 1.0])  # not orthonormal: scipy orthogonalises it first
    want = Rotation.from_matrix(skewed).as_quat()
    assert np.array_equal(rotation_of(skewed).as_quat(), want)
    assert not np.array_equal(Rotation.from_matrix(skewed, assume_valid=True).as_quat(), want)
    with pytest.raises(ValueError, match="determinant"):
        rotation_of(-R)  # a reflection
