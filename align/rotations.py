"""Rotations: skew matrices, rotation vectors, quaternions, the project's Euler angles.

Conventions are those of the package docstring: ``C_a_b`` projects frame a into b,
quaternions are scalar first ``[w, x, y, z]`` with the Hamilton product, and
``C_b_n = Rz(psi) @ Rx(theta) @ Ry(gamma)`` (pitch about x, roll about y, yaw about z).

The scalar kernels ``*_f`` work on row-major 3x3 matrices as 9-tuples of floats
(:data:`Mat9`) and are compiled by :func:`compiled.jit`; the navigators and the truth
builder call them per sample, and the numpy functions of the same rotation wrap them.
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit

_SMALL_ANGLE = 1e-8  # rad: below this the series forms are exact to double precision
_SMALL2 = _SMALL_ANGLE**2  # rad^2: below, the 2nd-order series of exp is exact

Mat9 = tuple[float, float, float, float, float, float, float, float, float]
"""A 3x3 matrix, row-major, as a tuple of 9 floats."""


# --- scalar kernels ------------------------------------------------------------------


@jit
def exp_skew_f(x: float, y: float, z: float) -> Mat9:
    """Row-major ``exp([r x])`` of the rotation vector r = (x, y, z) (Rodrigues)."""
    a2 = x * x + y * y + z * z
    if a2 < _SMALL2:
        s, c = 1.0, 0.5
    else:
        a = math.sqrt(a2)
        s = math.sin(a) / a
        sh = math.sin(0.5 * a)
        c = 2.0 * sh * sh / a2  # (1 - cos a) / a^2 without cancellation
    # I + s K + c K^2, K^2 = r r^T - a2 I
    return (
        1.0 + c * (x * x - a2),
        c * x * y - s * z,
        c * x * z + s * y,
        c * x * y + s * z,
        1.0 + c * (y * y - a2),
        c * y * z - s * x,
        c * x * z - s * y,
        c * y * z + s * x,
        1.0 + c * (z * z - a2),
    )


@jit
def mul_f(p: Mat9, q: Mat9) -> Mat9:
    """Row-major 3x3 product p @ q."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = p
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = q
    return (
        p0 * q0 + p1 * q3 + p2 * q6,
        p0 * q1 + p1 * q4 + p2 * q7,
        p0 * q2 + p1 * q5 + p2 * q8,
        p3 * q0 + p4 * q3 + p5 * q6,
        p3 * q1 + p4 * q4 + p5 * q7,
        p3 * q2 + p4 * q5 + p5 * q8,
        p6 * q0 + p7 * q3 + p8 * q6,
        p6 * q1 + p7 * q4 + p8 * q7,
        p6 * q2 + p7 * q5 + p8 * q8,
    )


@jit
def quat_from_matrix_f(C: Mat9) -> tuple[float, float, float, float]:
    """``q_a_b`` (scalar first, w >= 0) from the row-major ``C_a_b``; Shepperd's stable
    branch choice (the largest of trace and diagonal, the first on a tie)."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = C
    tr = c00 + c11 + c22
    m = max(tr, c00, c11, c22)
    if m == tr:
        r = math.sqrt(1.0 + tr)
        q = (0.5 * r, (c21 - c12) / (2 * r), (c02 - c20) / (2 * r), (c10 - c01) / (2 * r))
    elif m == c00:
        r = math.sqrt(1.0 + 2 * c00 - tr)
        q = ((c21 - c12) / (2 * r), 0.5 * r, (c01 + c10) / (2 * r), (c02 + c20) / (2 * r))
    elif m == c11:
        r = math.sqrt(1.0 + 2 * c11 - tr)
        q = ((c02 - c20) / (2 * r), (c01 + c10) / (2 * r), 0.5 * r, (c12 + c21) / (2 * r))
    else:
        r = math.sqrt(1.0 + 2 * c22 - tr)
        q = ((c10 - c01) / (2 * r), (c02 + c20) / (2 * r), (c12 + c21) / (2 * r), 0.5 * r)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


@jit
def rotvec_from_quat_f(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Rotation vector of the unit quaternion ``[w, x, y, z]`` (shortest rotation)."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < _SMALL_ANGLE:
        return 2.0 * x / w, 2.0 * y / w, 2.0 * z / w
    k = 2.0 * math.atan2(s, w) / s
    return k * x, k * y, k * z


@jit
def rotvec_from_matrix_f(C: Mat9) -> tuple[float, float, float]:
    """Rotation vector (angle in [0, pi]) of the row-major rotation matrix ``C``."""
    w, x, y, z = quat_from_matrix_f(C)
    return rotvec_from_quat_f(w, x, y, z)


def mat9(C: np.ndarray) -> Mat9:
    """A (3, 3) array as a row-major :data:`Mat9`."""
    return tuple(np.asarray(C, dtype=float).ravel().tolist())  # type: ignore[return-value]


# --- numpy API -----------------------------------------------------------------------


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors, the arithmetic of ``np.cross`` on plain floats (whose
    axis handling costs some 10 us a call, twice per filter update)."""
    ax, ay, az = np.asarray(a, dtype=float).tolist()
    bx, by, bz = np.asarray(b, dtype=float).tolist()
    return np.array((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx))


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotation_matrix_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix ``exp([rv x])`` (:func:`exp_skew_f`)."""
    x, y, z = np.asarray(rv, dtype=float).tolist()
    return np.array(exp_skew_f(x, y, z)).reshape(3, 3)


def rotvec_from_rotation_matrix(C: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_matrix_from_rotvec` (angle in [0, pi])."""
    return np.array(rotvec_from_matrix_f(mat9(C)))


def quat_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of the rotation vector ``rv``."""
    angle = float(np.sqrt(rv @ rv))
    if angle < _SMALL_ANGLE:
        return np.concatenate(([1.0 - angle**2 / 8.0], 0.5 * rv))
    return np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) / angle * rv))


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion (shortest rotation)."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    return np.array(rotvec_from_quat_f(w, x, y, z))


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
    """``q_a_b`` (scalar first, w >= 0) from ``C_a_b``; Shepperd's stable branch choice
    (:func:`quat_from_matrix_f`)."""
    return np.array(quat_from_matrix_f(mat9(C)))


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
