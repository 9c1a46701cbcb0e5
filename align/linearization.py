"""The point every measurement model is linearised at: one filter update's view of the
SINS, the dead reckoning, the installation estimate and the aiding speed.

Frames: b the IMU body, m the vehicle (x right, y forward, z up, origin at the rear axle
centre), n the local level ENU; ``C_b_n`` takes b to n. SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from align.dead_reckoning import _cross, _imu_velocity_m_f
from align.earth import omega_in_f
from align.error_model import _f3, _lever_arm_alpha_partial, _mv
from compiled import jit


@dataclass(frozen=True, eq=False)
class LinearizationPoint:
    """What the measurement models read at one filter update (SI units).

    t            the update instant, s
    C_b_n        SINS attitude, b to ENU (3, 3)
    v_n          SINS velocity of the IMU point, ENU, m/s (3,)
    h            SINS height, m
    C_b_n_dr     DR attitude, b to ENU (3, 3)
    C_b_m, C_m_b the current installation estimate, b to m and m to b (3, 3)
    speed        the aiding speed at the sensor point divided by ``1 + dK_hat``, m/s
    speed_valid  False until the first aiding speed has arrived (``speed`` is then 0)
    omega_nb_b   body rate against the local level at the update instant, b, rad/s: the
                 latest compensated gyro rate minus the Earth and transport rate
    omega_nb_m   the same in m, ``C_b_m omega_nb_b``
    v_imu_m      IMU-point velocity in m from ``speed`` and the lever arms, m/s (3,)
    speed_lin, v_imu_m_lin  the same from the SINS (its velocity moved to the sensor
                 point): where the velocity difference is linearised. Linearised at the
                 measured speed, H would carry the speed's own noise n, and with
                 z ~ -n the update's H^T z has the mean sigma_n^2: a bias that walked
                 the barely observable scale factor to +2000 ppm on straight drives
    lever_alpha  partial of ``v_imu_m`` wrt alpha (3, 3), see
                 :func:`align.error_model.lever_arm_alpha_partial`
    f_n          specific force in n, mean over the filter interval, m/s^2 (3,)
    a_forward    specific force along the vehicle axis y_m (acceleration plus the grade's
                 share of gravity), m/s^2
    baro_height  barometric height of a fresh sample less the bias estimate, m; None
                 when there is none
    """

    t: float
    C_b_n: np.ndarray
    v_n: np.ndarray
    h: float
    C_b_n_dr: np.ndarray
    C_b_m: np.ndarray
    C_m_b: np.ndarray
    speed: float
    speed_valid: bool
    omega_nb_b: np.ndarray
    omega_nb_m: np.ndarray
    v_imu_m: np.ndarray
    speed_lin: float
    v_imu_m_lin: np.ndarray
    lever_alpha: np.ndarray
    f_n: np.ndarray
    a_forward: float
    baro_height: float | None


def linearization_point(
    t: float,
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    lat: float,
    h: float,
    C_b_n_dr: np.ndarray,
    C_b_m: np.ndarray,
    C_m_b: np.ndarray,
    speed: float,
    f_n: np.ndarray,
    omega_ib_b: np.ndarray,
    r_sensor_m: np.ndarray,
    r_imu_m: np.ndarray,
    *,
    speed_valid: bool = True,
    baro_height: float | None = None,
) -> LinearizationPoint:
    """The point of one update from the navigators' values.

    ``C_b_n``, ``v_n``, ``lat``, ``h``: the SINS; ``C_b_n_dr``: the DR; ``C_b_m``,
    ``C_m_b``: the installation estimate; ``speed``: the compensated aiding speed;
    ``f_n``: the interval's mean specific force in n; ``omega_ib_b``: the latest gyro
    rate, compensated (velocities are compared at the update instant, so the lever arms
    use it rather than the interval mean, which lags body bounce at 1-2 Hz by half an
    update interval: ~0.02 m/s at 1.35 m); ``r_sensor_m``, ``r_imu_m``: the lever arms.
    """
    omega_nb_b, omega_nb_m, v_imu_m, speed_lin, v_imu_m_lin, lever_alpha, a_forward = _point_f(
        _f3(C_b_n),
        _f3(v_n),
        float(lat),
        float(h),
        _f3(C_b_m),
        float(speed),
        _f3(f_n),
        _f3(omega_ib_b),
        _f3(r_sensor_m),
        _f3(r_imu_m),
    )
    return LinearizationPoint(
        t=float(t),
        C_b_n=C_b_n,
        v_n=v_n,
        h=h,
        C_b_n_dr=C_b_n_dr,
        C_b_m=C_b_m,
        C_m_b=C_m_b,
        speed=speed,
        speed_valid=speed_valid,
        omega_nb_b=omega_nb_b,
        omega_nb_m=omega_nb_m,
        v_imu_m=v_imu_m,
        speed_lin=speed_lin,
        v_imu_m_lin=v_imu_m_lin,
        lever_alpha=lever_alpha,
        f_n=f_n,
        a_forward=a_forward,
        baro_height=baro_height,
    )


@jit
def _point_f(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    lat: float,
    h: float,
    C_b_m: np.ndarray,
    speed: float,
    f_n: np.ndarray,
    omega_ib_b: np.ndarray,
    r_s: np.ndarray,
    r_i: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, float]:
    """The derived fields of :func:`linearization_point`: ``(omega_nb_b, omega_nb_m,
    v_imu_m, speed_lin, v_imu_m_lin, lever_alpha, a_forward)``."""
    wie_n, wie_u, wen_e, wen_n, wen_u, _, _, _ = omega_in_f(lat, h, v_n[0], v_n[1])
    omega_in_n = np.array([wen_e, wie_n + wen_n, wie_u + wen_u])
    omega_nb_b = omega_ib_b - _mv(C_b_n.T, omega_in_n)
    omega_nb_m = _mv(C_b_m, omega_nb_b)
    w = (omega_nb_m[0], omega_nb_m[1], omega_nb_m[2])
    rs, ri = (r_s[0], r_s[1], r_s[2]), (r_i[0], r_i[1], r_i[2])
    arm = (rs[0] - ri[0], rs[1] - ri[1], rs[2] - ri[2])
    # the SINS velocity moved to the sensor point, along y_m
    speed_lin = _mv(C_b_m, _mv(C_b_n.T, v_n))[1] + _cross(w, arm)[1]
    v_imu_m = np.array(_imu_velocity_m_f(speed, w, rs, ri))
    v_imu_m_lin = np.array(_imu_velocity_m_f(speed_lin, w, rs, ri))
    # the body squats with the drive force: the specific force along the vehicle axis,
    # not the kinematic acceleration
    forward_n = _mv(C_b_n, C_b_m[1])  # y_m in n: row 1 of C_b_m is column 1 of C_m_b
    a_forward = f_n[0] * forward_n[0] + f_n[1] * forward_n[1] + f_n[2] * forward_n[2]
    lever_alpha = _lever_arm_alpha_partial(omega_nb_m, r_s, r_i)
    return omega_nb_b, omega_nb_m, v_imu_m, speed_lin, v_imu_m_lin, lever_alpha, a_forward
