"""The measurements of :mod:`align.measurements` as functions of plain arrays.

Each builds one :class:`~align.measurements.Measurement` (z, H (m, 26), R) from the
navigators' outputs without a :class:`~align.linearization.LinearizationPoint`, or
returns ``None`` when an input is not finite. The aligner uses the models of
:mod:`align.measurements`; these serve what builds measurements at given states: the
information limit linearised at a drive's truth (``scripts/covariance_limit.py``) and the
tests. Both share the models' compiled cores (``fill_attitude``, ``fill_velocity``,
``fill_nhc``, ``fill_velocity_covariance``), so a change of the model is a change of these.

Sign conventions: those of :mod:`align.error_model`.
"""

from __future__ import annotations

import math

import numpy as np

from align.error_model import DPOS, I_BARO, N_STATES, _f3
from align.measurements import (
    Measurement,
    along_track_jacobian,
    fill_attitude,
    fill_nhc,
    fill_velocity,
    fill_velocity_covariance,
)


def attitude_measurement(
    C_b_n_sins: np.ndarray, C_b_n_dr: np.ndarray, sigma_rad: float
) -> Measurement | None:
    """SINS-minus-DR attitude (3): H = [I on phi, -I on phi_D]."""
    z, H, R = np.empty(3), np.empty((3, N_STATES)), np.empty((3, 3))
    if not fill_attitude(z, H, R, _f3(C_b_n_sins), _f3(C_b_n_dr), float(sigma_rad)):
        return None
    return Measurement("attitude", z, H, R)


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
    if not fill_velocity(
        z, H, _f3(v_sins_n), _f3(C_b_n_dr), _f3(v_imu_m), float(speed), _f3(C_m_b), lever
    ):
        return None
    return Measurement("velocity", z, H, np.eye(3) * sigma_mps**2)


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
    if along_track_only:
        u = C_m_n[:, 1]
        z = np.array([u @ m.z])
        return Measurement(
            m.name, z, along_track_jacobian(m.H, C_m_n, m.z), np.array([[sigma_speed**2]])
        )
    R = np.empty((3, 3))
    fill_velocity_covariance(R, _f3(C_m_n), sigma_speed, sigma_lateral, sigma_vertical)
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
    """SINS height minus barometric height (1), ``height`` less the bias estimate."""
    if not (math.isfinite(h_sins) and math.isfinite(height)):
        return None
    H = np.zeros((1, N_STATES))
    H[0, DPOS.start + 2] = 1.0
    H[0, I_BARO] = -1.0  # the barometer reads h + b: z = dh - (b - b_hat)
    return Measurement("baro", np.array([h_sins - height]), H, np.array([[sigma_m**2]]))
