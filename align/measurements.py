"""Measurement builders ``(z, H, R)`` for the 25-state filter (paper section 4).

Each measurement has its nonlinear function (what is computed from the navigators'
outputs) written separately from its builder, so the tests can finite-difference it
against the H rows. Builders return ``None`` when the measurement is unavailable
(non-finite inputs). The innovation is ``z - H x``; in the closed-loop filter x is zero
after each reset, so the innovation is ``z`` itself.

Sign conventions: those of :mod:`align.error_model` (errors are computed - true;
``alpha`` is ``alpha_true - alpha_hat``; ``C_b_m = rotation_matrix_from_rotvec(alpha)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from align.error_model import (
    ALPHA,
    DPOS,
    DV,
    I_DK,
    N_STATES,
    PHI,
    PHI_D,
    dr_velocity_error_partials,
)
from align.rotations import rotvec_from_rotation_matrix, skew


@dataclass(frozen=True, slots=True)
class Measurement:
    """One measurement set: name, z (m,), H (m, 25), R (m, m)."""

    name: str
    z: np.ndarray
    H: np.ndarray
    R: np.ndarray


# --- nonlinear measurement functions ----------------------------------------------------


def attitude_difference(C_b_n_sins: np.ndarray, C_b_n_dr: np.ndarray) -> np.ndarray:
    """Small rotation between the two attitudes, ENU, rad, shape (3,).

    ``rotvec(C_dr C_sins^T)``: with both computed attitudes written as
    ``(I - [phi x]) C_b_n`` this is ``phi - phi_D`` to first order, with no Euler-angle
    singularity. Both navigators share the b frame (same gyros), so no b-frame term enters.
    """
    return rotvec_from_rotation_matrix(C_b_n_dr @ C_b_n_sins.T)


def dr_velocity_n(C_b_n_dr: np.ndarray, C_m_b: np.ndarray, v_imu_m: np.ndarray) -> np.ndarray:
    """DR velocity of the IMU point in n, m/s: ``C_b_n_D C_m_b v_imu_m``, shape (3,)."""
    return C_b_n_dr @ (C_m_b @ v_imu_m)


def velocity_difference(v_sins_n: np.ndarray, v_dr_n: np.ndarray) -> np.ndarray:
    """SINS minus DR velocity, ENU, m/s, shape (3,)."""
    return v_sins_n - v_dr_n


def nhc_velocity(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
) -> np.ndarray:
    """Lateral (x_m) and vertical (z_m) velocity of the rear-axle centre, m/s, shape (2,).

    The SINS velocity of the IMU point is projected into m with the current installation
    estimate and moved to the rear axle (where the constraint holds) with
    ``v_axle = v_imu - omega_nb x r_imu`` (all in m). Zero when there is no slip or jump.
    """
    v_imu_m = C_b_m @ (C_b_n.T @ v_n)
    wx, wy, wz = (C_b_m @ omega_nb_b).tolist()
    rx, ry, rz = np.asarray(r_imu_m, dtype=float).tolist()
    # x and z of v_imu_m - omega_nb_m x r_imu_m (np.cross costs ~20 us per call)
    return np.array([v_imu_m[0] - (wy * rz - wz * ry), v_imu_m[2] - (wx * ry - wy * rx)])


# --- builders ---------------------------------------------------------------------------


def _finite(*arrays: object) -> bool:
    # one ufunc per argument and no np.all wrapper: this runs for every update
    return all(bool(np.isfinite(a).all()) for a in arrays)


def attitude_measurement(
    C_b_n_sins: np.ndarray, C_b_n_dr: np.ndarray, sigma_rad: float
) -> Measurement | None:
    """SINS-minus-DR attitude (3): H = [I on phi, -I on phi_D]."""
    if not _finite(C_b_n_sins, C_b_n_dr):
        return None
    z = attitude_difference(C_b_n_sins, C_b_n_dr)
    H = np.zeros((3, N_STATES))
    H[:, PHI] = np.eye(3)
    H[:, PHI_D] = -np.eye(3)
    return Measurement("attitude", z, H, np.eye(3) * sigma_rad**2)


def velocity_measurement(
    v_sins_n: np.ndarray,
    C_b_n_dr: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    sigma_mps: float,
    lever_alpha: np.ndarray | None = None,
) -> Measurement | None:
    """SINS-minus-DR velocity (3).

    ``v_imu_m``: the IMU-point velocity in m from the compensated aiding speed;
    ``speed``: that speed at the sensor point. ``dz = dv - dv_D(phi_D, alpha, dK)``;
    ``lever_alpha``: see :func:`align.error_model.lever_arm_alpha_partial`.
    """
    if not _finite(v_sins_n, C_b_n_dr, v_imu_m, speed):
        return None
    v_dr = dr_velocity_n(C_b_n_dr, C_m_b, v_imu_m)
    z = velocity_difference(v_sins_n, v_dr)
    J_phi, J_alpha, J_dk = dr_velocity_error_partials(
        C_b_n_dr, v_dr, v_imu_m, speed, C_m_b, lever_alpha
    )
    H = np.zeros((3, N_STATES))
    H[:, DV] = np.eye(3)
    H[:, PHI_D] = -J_phi
    H[:, ALPHA] = -J_alpha
    H[:, I_DK] = -J_dk
    return Measurement("velocity", z, H, np.eye(3) * sigma_mps**2)


def nhc_measurement(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
    sigma_mps: float,
) -> Measurement | None:
    """Non-holonomic constraint (2): lateral and vertical rear-axle velocity -> 0.

    First order: ``dv_axle_m = C_n_m dv - C_n_m [v_n x] phi + ([v_imu_m x]
    + [r x][omega_m x]) alpha``; rows x and z.
    """
    if not _finite(C_b_n, v_n, C_b_m, omega_nb_b):
        return None
    z = nhc_velocity(C_b_n, v_n, C_b_m, omega_nb_b, r_imu_m)
    C_n_m = C_b_m @ C_b_n.T
    v_imu_m = C_n_m @ v_n
    omega_m = C_b_m @ omega_nb_b
    H3 = np.zeros((3, N_STATES))
    H3[:, DV] = C_n_m
    H3[:, PHI] = -C_n_m @ skew(v_n)
    H3[:, ALPHA] = skew(v_imu_m) + skew(np.asarray(r_imu_m, dtype=float)) @ skew(omega_m)
    H = H3[[0, 2]]
    return Measurement("nhc", z, H, np.eye(2) * sigma_mps**2)


def baro_measurement(h_sins: float, height: float, sigma_m: float) -> Measurement | None:
    """SINS height minus barometric height (1)."""
    if not _finite(h_sins, height):
        return None
    H = np.zeros((1, N_STATES))
    H[0, DPOS.start + 2] = 1.0
    return Measurement("baro", np.array([h_sins - height]), H, np.array([[sigma_m**2]]))
