"""xArm7 kinematics from the official modified Denavit–Hartenberg table, and pose conventions.

Modified DH (Craig): ``T_{i−1,i} = Rx(α_{i−1}) · Tx(a_{i−1}) · Rz(θ_i) · Tz(d_i)``, with (mm, rad)
d = 267, 0, 293, 0, 342.5, 0, 97; α = 0, −π/2, π/2, π/2, π/2, π/2, −π/2;
a = 0, 0, 0, 52.5, 77.5, 0, 76 (xarm_ros2 ``xarm7_default_kinematics.yaml``). At q = 0 the flange
is at (206, 0, 120.5) mm in the base frame B, pointing down.

Poses ``u = [x, y, z, roll, pitch, yaw]`` are xArm-style: mm and degrees, fixed-axis roll-pitch-yaw
(``R = Rz(yaw) · Ry(pitch) · Rx(roll)``, scipy's extrinsic ``"xyz"``). Matrices are 4 × 4 in mm.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

MDH_D_MM = np.array([267.0, 0.0, 293.0, 0.0, 342.5, 0.0, 97.0])
MDH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2])
MDH_A_MM = np.array([0.0, 0.0, 0.0, 52.5, 77.5, 0.0, 76.0])
JOINT_LIMITS_RAD = np.array([
    [-2 * np.pi, 2 * np.pi], [-2.059, 2.0944], [-2 * np.pi, 2 * np.pi], [-0.19198, 3.927],
    [-2 * np.pi, 2 * np.pi], [-1.69297, np.pi], [-2 * np.pi, 2 * np.pi],
])
JOINT_EFFORT_NM = np.array([50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0])
JOINT_VELOCITY_RAD_S = 3.14


def mdh_transform(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """One modified-DH link transform (4 × 4, mm)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([
        [ct, -st, 0.0, a],
        [st * ca, ct * ca, -sa, -sa * d],
        [st * sa, ct * sa, ca, ca * d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Flange pose ``T_B,flange`` (4 × 4, mm) for joint angles ``q`` (7, rad)."""
    T = np.eye(4)
    for i in range(7):
        T = T @ mdh_transform(MDH_ALPHA[i], MDH_A_MM[i], float(q[i]), MDH_D_MM[i])
    return T


def jacobian(q: np.ndarray, T_flange_tcp: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6 × 7) of the TCP ``T_B,flange(q) · T_flange_tcp`` in B.

    Rows dx, dy, dz (mm/rad), then the angular velocity ω (rad/rad); central differences of
    :func:`forward_kinematics`.
    """
    q = np.asarray(q, dtype=float)
    J = np.zeros((6, 7))
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        Tp = forward_kinematics(q + dq) @ T_flange_tcp
        Tm = forward_kinematics(q - dq) @ T_flange_tcp
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps)
        dR = Tp[:3, :3] @ Tm[:3, :3].T  # ≈ I + [ω]× · 2ε
        J[3:, i] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (4 * eps)
    return J


def within_limits(q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Per-joint bool: is ``q`` inside the joint limits?"""
    q = np.asarray(q, dtype=float)
    return (q >= JOINT_LIMITS_RAD[:, 0] - tol) & (q <= JOINT_LIMITS_RAD[:, 1] + tol)


def pose_to_matrix(u: np.ndarray) -> np.ndarray:
    """``u = [x, y, z (mm), roll, pitch, yaw (deg)]`` → 4 × 4 (fixed-axis RPY)."""
    u = np.asarray(u, dtype=float)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", u[3:6], degrees=True).as_matrix()
    T[:3, 3] = u[:3]
    return T


def rotation_of(R: np.ndarray) -> Rotation:
    """``Rotation.from_matrix(R)`` for a 3 × 3 matrix, without scipy's checks where R is a rotation already.

    scipy tests every matrix (determinant > 0, ``R·Rᵀ`` within 1e-12 of I, else it orthogonalises it)
    at ≈ 100–190 µs a call (≈ 35–45 µs without them); the products of rotations that the twin
    composes are orthonormal to ≈ 1e-15.
    Where ``R·Rᵀ`` is within 1e-13 of I everywhere (ten times inside scipy's test, so that the rounding
    of the two sums cannot disagree) and the determinant is positive, scipy would use R as it is: the
    same quaternion, bit for bit, from ``assume_valid``.
    Any other matrix takes scipy's full path (its orthogonalisation, or its error).
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        (a, b, c), (d, e, f), (g, h, i) = R.tolist()
        det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
        off = max(abs(a * a + b * b + c * c - 1), abs(d * d + e * e + f * f - 1), abs(g * g + h * h + i * i - 1),
                  abs(a * d + b * e + c * f), abs(a * g + b * h + c * i), abs(d * g + e * h + f * i))  # R·Rᵀ − I
        if det > 0 and off <= 1e-13:  # NaN fails both
            return Rotation.from_matrix(R, assume_valid=True)
    return Rotation.from_matrix(R)


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    """4 × 4 → ``u = [x, y, z (mm), roll, pitch, yaw (deg)]``; roll is wrapped into (−180, 180]."""
    rpy = rotation_of(np.asarray(T)[:3, :3]).as_euler("xyz", degrees=True)
    return np.concatenate([np.asarray(T)[:3, 3], rpy])


def pose_delta(u_from: np.ndarray, u_to: np.ndarray) -> np.ndarray:
    """``u_to − u_from`` with the angles wrapped into (−180, 180] degrees."""
    d = np.asarray(u_to, dtype=float) - np.asarray(u_from, dtype=float)
    d[3:] = (d[3:] + 180.0) % 360.0 - 180.0
    return d


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4 × 4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out
