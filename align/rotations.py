"""Rotations: skew matrices, rotation vectors, quaternions, the project's Euler angles.

Conventions are those of the package docstring: ``C_a_b`` projects frame a into b,
quaternions are scalar first ``[w, x, y, z]`` with the Hamilton product, and
``C_b_n = Rz(psi) @ Rx(theta) @ Ry(gamma)`` (pitch about x, roll about y, yaw about z).
"""

from __future__ import annotations

import numpy as np

_SMALL_ANGLE = 1e-8  # rad: below this the series forms are exact to double precision


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``."""
    return np.array(
        [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
    )


def rotation_matrix_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix ``exp([rv x])``."""
    angle2 = float(rv @ rv)
    K = skew(rv)
    if angle2 < _SMALL_ANGLE**2:
        return np.eye(3) + K + 0.5 * K @ K
    angle = np.sqrt(angle2)
    return (
        np.eye(3)
        + (np.sin(angle) / angle) * K
        + ((1.0 - np.cos(angle)) / angle2) * K @ K
    )


def rotvec_from_rotation_matrix(C: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_matrix_from_rotvec` (angle in [0, pi])."""
    return rotvec_from_quat(quat_from_rotation_matrix(C))


def quat_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of the rotation vector ``rv``."""
    angle = float(np.sqrt(rv @ rv))
    if angle < _SMALL_ANGLE:
        return np.concatenate(([1.0 - angle**2 / 8.0], 0.5 * rv))
    return np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) / angle * rv))


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion (shortest rotation)."""
    if q[0] < 0.0:
        q = -q
    s = float(np.sqrt(q[1:] @ q[1:]))
    if s < _SMALL_ANGLE:
        return 2.0 * q[1:] / q[0]
    return 2.0 * np.arctan2(s, q[0]) / s * q[1:]


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` (apply q first, then p)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    return q / np.sqrt(q @ q)


def rotation_matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """``C_a_b`` from ``q_a_b`` (scalar first)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_rotation_matrix(C: np.ndarray) -> np.ndarray:
    """``q_a_b`` (scalar first, w >= 0) from ``C_a_b``; Shepperd's stable branch choice."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    candidates = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = int(np.argmax(candidates))
    if i == 0:
        r = np.sqrt(1.0 + tr)
        q = np.array(
            [0.5 * r, (C[2, 1] - C[1, 2]) / (2 * r), (C[0, 2] - C[2, 0]) / (2 * r),
             (C[1, 0] - C[0, 1]) / (2 * r)]
        )
    elif i == 1:
        r = np.sqrt(1.0 + 2 * C[0, 0] - tr)
        q = np.array(
            [(C[2, 1] - C[1, 2]) / (2 * r), 0.5 * r, (C[0, 1] + C[1, 0]) / (2 * r),
             (C[0, 2] + C[2, 0]) / (2 * r)]
        )
    elif i == 2:
        r = np.sqrt(1.0 + 2 * C[1, 1] - tr)
        q = np.array(
            [(C[0, 2] - C[2, 0]) / (2 * r), (C[0, 1] + C[1, 0]) / (2 * r), 0.5 * r,
             (C[1, 2] + C[2, 1]) / (2 * r)]
        )
    else:
        r = np.sqrt(1.0 + 2 * C[2, 2] - tr)
        q = np.array(
            [(C[1, 0] - C[0, 1]) / (2 * r), (C[0, 2] + C[2, 0]) / (2 * r),
             (C[1, 2] + C[2, 1]) / (2 * r), 0.5 * r]
        )
    return q if q[0] >= 0.0 else -q


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def C_b_n_from_euler(pitch: float, roll: float, yaw: float) -> np.ndarray:
    """``C_b_n = Rz(yaw) @ Rx(pitch) @ Ry(roll)``; yaw counter-clockwise from north."""
    return rot_z(yaw) @ rot_x(pitch) @ rot_y(roll)


def euler_from_C_b_n(C_b_n: np.ndarray) -> tuple[float, float, float]:
    """``(pitch, roll, yaw)`` of :func:`C_b_n_from_euler`; pitch in [-pi/2, pi/2]."""
    pitch = float(np.arcsin(np.clip(C_b_n[2, 1], -1.0, 1.0)))
    roll = float(np.arctan2(-C_b_n[2, 0], C_b_n[2, 2]))
    yaw = float(np.arctan2(-C_b_n[0, 1], C_b_n[1, 1]))
    return pitch, roll, yaw


def heading_deg_from_yaw(yaw: float) -> float:
    """Heading clockwise from north in degrees [0, 360) from the counter-clockwise yaw."""
    return float(np.degrees(-yaw) % 360.0)


def orthonormalize(C: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD), to remove rounding drift."""
    U, _, Vt = np.linalg.svd(C)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R
