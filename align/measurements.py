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

import math
from dataclasses import dataclass

import numpy as np

from compiled import jit
from align.error_model import (
    _ALPHA,
    _DV,
    _PHI,
    _PHI_D,
    DPOS,
    I_DK,
    N_STATES,
    _dr_velocity_error_partials,
    _f3,
    _mm,
    _mv,
    _skew,
)
from align.rotations import rotvec_from_rotation_matrix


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


@jit
def _dr_velocity_n(C_b_n_dr: np.ndarray, C_m_b: np.ndarray, v_imu_m: np.ndarray) -> np.ndarray:
    return _mv(C_b_n_dr, _mv(C_m_b, v_imu_m))


def dr_velocity_n(C_b_n_dr: np.ndarray, C_m_b: np.ndarray, v_imu_m: np.ndarray) -> np.ndarray:
    """DR velocity of the IMU point in n, m/s: ``C_b_n_D C_m_b v_imu_m``, shape (3,)."""
    return _dr_velocity_n(_f3(C_b_n_dr), _f3(C_m_b), _f3(v_imu_m))


def velocity_difference(v_sins_n: np.ndarray, v_dr_n: np.ndarray) -> np.ndarray:
    """SINS minus DR velocity, ENU, m/s, shape (3,)."""
    return v_sins_n - v_dr_n


@jit
def _nhc_velocity(
    C_b_n: np.ndarray, v_n: np.ndarray, C_b_m: np.ndarray, omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
) -> np.ndarray:
    v_imu_m = _mv(C_b_m, _mv(C_b_n.T, v_n))
    w = _mv(C_b_m, omega_nb_b)
    wx, wy, wz = w[0], w[1], w[2]
    rx, ry, rz = r_imu_m[0], r_imu_m[1], r_imu_m[2]
    # x and z of v_imu_m - omega_nb_m x r_imu_m
    return np.array([v_imu_m[0] - (wy * rz - wz * ry), v_imu_m[2] - (wx * ry - wy * rx)])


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
    return _nhc_velocity(_f3(C_b_n), _f3(v_n), _f3(C_b_m), _f3(omega_nb_b), _f3(r_imu_m))


# --- row fillers (compiled with the filter) and builders --------------------------------
# The fillers write z and H into the caller's arrays (the aligner's compiled update uses
# preallocated ones) and return False, writing nothing, for non-finite inputs; the
# builders wrap them into a Measurement.


@jit
def fill_velocity(
    z: np.ndarray, H: np.ndarray, v_sins_n: np.ndarray, C_b_n_dr: np.ndarray,
    v_imu_m: np.ndarray, speed: float, C_m_b: np.ndarray, lever_alpha: np.ndarray,
) -> bool:
    """z (3,), H (3, 25) of :func:`velocity_measurement`."""
    if not (np.isfinite(v_sins_n).all() and np.isfinite(C_b_n_dr).all()
            and np.isfinite(v_imu_m).all() and np.isfinite(speed)):
        return False
    v_dr = _dr_velocity_n(C_b_n_dr, C_m_b, v_imu_m)
    z[:] = v_sins_n - v_dr
    J_phi, J_alpha, J_dk = _dr_velocity_error_partials(
        C_b_n_dr, v_dr, v_imu_m, speed, C_m_b, lever_alpha
    )
    H[:, :] = 0.0
    for i in range(3):
        H[i, _DV + i] = 1.0
    H[:, _PHI_D:_PHI_D + 3] = -J_phi
    H[:, _ALPHA:_ALPHA + 3] = -J_alpha
    H[:, I_DK] = -J_dk
    return True


@jit
def fill_nhc(
    z: np.ndarray, H: np.ndarray, C_b_n: np.ndarray, v_n: np.ndarray, C_b_m: np.ndarray,
    omega_nb_b: np.ndarray, r_imu_m: np.ndarray,
) -> bool:
    """z (2,), H (2, 25) of :func:`nhc_measurement`."""
    if not (np.isfinite(C_b_n).all() and np.isfinite(v_n).all()
            and np.isfinite(C_b_m).all() and np.isfinite(omega_nb_b).all()):
        return False
    z[:] = _nhc_velocity(C_b_n, v_n, C_b_m, omega_nb_b, r_imu_m)
    C_n_m = _mm(C_b_m, C_b_n.T)
    v_imu_m = _mv(C_n_m, v_n)
    omega_m = _mv(C_b_m, omega_nb_b)
    H_phi = -_mm(C_n_m, _skew(v_n))
    H_alpha = _skew(v_imu_m) + _mm(_skew(r_imu_m), _skew(omega_m))
    H[:, :] = 0.0
    for k in range(2):  # rows x and z of the m-frame velocity error
        row = 2 * k
        H[k, _DV:_DV + 3] = C_n_m[row]
        H[k, _PHI:_PHI + 3] = H_phi[row]
        H[k, _ALPHA:_ALPHA + 3] = H_alpha[row]
    return True


def attitude_measurement(
    C_b_n_sins: np.ndarray, C_b_n_dr: np.ndarray, sigma_rad: float
) -> Measurement | None:
    """SINS-minus-DR attitude (3): H = [I on phi, -I on phi_D]."""
    if not (np.isfinite(C_b_n_sins).all() and np.isfinite(C_b_n_dr).all()):
        return None
    z = attitude_difference(C_b_n_sins, C_b_n_dr)
    return Measurement("attitude", z, attitude_H(), np.eye(3) * sigma_rad**2)


def attitude_H() -> np.ndarray:
    """H (3, 25) of the attitude difference: I on phi, -I on phi_D."""
    H = np.zeros((3, N_STATES))
    for i in range(3):
        H[i, _PHI + i] = 1.0
        H[i, _PHI_D + i] = -1.0
    return H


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
    z, H = np.empty(3), np.empty((3, N_STATES))
    lever = np.zeros((3, 3)) if lever_alpha is None else _f3(lever_alpha)
    if not fill_velocity(z, H, _f3(v_sins_n), _f3(C_b_n_dr), _f3(v_imu_m), float(speed),
                         _f3(C_m_b), lever):
        return None
    return Measurement("velocity", z, H, np.eye(3) * sigma_mps**2)


def constraint_sigmas(
    omega_z: float,
    a_forward: float,
    speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
    slip_gain: float,
    pitch_gain: float,
) -> tuple[float, float]:
    """How wrong the non-holonomic constraint is now: (lateral, vertical) sigma, m/s.

    Real tyres corner with a slip angle: the rear axle slides sideways by about
    ``slip_gain * a_lat * V`` with ``a_lat = omega_z V`` (``slip_gain``, s^2/m, is the rear
    slip angle per lateral acceleration; 0.0037 measured on the project's car, 0.62 deg
    at 0.3 g). The body squats and dives on its suspension with the drive and brake
    force, so the velocity leaves the chassis plane by ``pitch_gain * a_forward * V``
    (``a_forward``: specific force along the vehicle axis, m/s^2, i.e. acceleration plus
    the grade's share of gravity; ``pitch_gain``, s^2/m, the body pitch per unit of it).
    Each is added to the steady level ``sigma_lateral`` / ``sigma_vertical``.
    """
    turn = slip_gain * abs(omega_z) * speed * speed
    squat = pitch_gain * abs(a_forward) * abs(speed)
    return math.hypot(sigma_lateral, turn), math.hypot(sigma_vertical, squat)


def velocity_noise_along_track(
    m: Measurement,
    C_m_n: np.ndarray,
    sigma_speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
    along_track_only: bool,
) -> Measurement:
    """Give the SINS-minus-DR velocity the noise it really has.

    The DR velocity lies along the vehicle's forward axis (column 1 of ``C_m_n``, the
    DR's vehicle axes in ENU): the aiding sensor's noise ``sigma_speed`` acts only along
    it; across it the DR velocity is the non-holonomic constraint, wrong only by what the
    tyres and suspension break (``sigma_lateral`` along x_m, ``sigma_vertical`` along
    z_m). When the explicit constraint is also used, the across-track rows would count
    the same information twice (and make the filter overconfident): ``along_track_only``
    keeps the one along-track row.
    """
    r, u, w = C_m_n[:, 0], C_m_n[:, 1], C_m_n[:, 2]
    if along_track_only:
        return Measurement(m.name, np.array([u @ m.z]), (u @ m.H)[None, :],
                           np.array([[sigma_speed**2]]))
    R = (sigma_speed**2 * np.outer(u, u) + sigma_lateral**2 * np.outer(r, r)
         + sigma_vertical**2 * np.outer(w, w))
    return Measurement(m.name, m.z, m.H, R)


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
    z, H = np.empty(2), np.empty((2, N_STATES))
    if not fill_nhc(z, H, _f3(C_b_n), _f3(v_n), _f3(C_b_m), _f3(omega_nb_b), _f3(r_imu_m)):
        return None
    return Measurement("nhc", z, H, np.eye(2) * sigma_mps**2)


def baro_measurement(h_sins: float, height: float, sigma_m: float) -> Measurement | None:
    """SINS height minus barometric height (1)."""
    if not (math.isfinite(h_sins) and math.isfinite(height)):
        return None
    H = np.zeros((1, N_STATES))
    H[0, DPOS.start + 2] = 1.0
    return Measurement("baro", np.array([h_sins - height]), H, np.array([[sigma_m**2]]))
