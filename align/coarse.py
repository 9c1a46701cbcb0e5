"""Static coarse alignment (analytic, double-vector / TRIAD) and the coarse-error protocol.

At rest the accelerometers read ``f_b = C_n_b [0, 0, g]`` and the gyros
``omega_ib_b = C_n_b omega_ie_n``, ``omega_ie_n = [0, W cos L, W sin L]``. The TRIAD
built on gravity (primary, exact direction) and Earth rate (secondary, gives the
heading) recovers ``C_b_n``.

First-order errors (ENU, ``C_b_n_computed = (I - [phi x]) C_b_n_true``) for
accelerometer bias ``nabla_n`` and gyro drift ``eps_n`` resolved in n:
``phi_E = -nabla_N / g``, ``phi_N = nabla_E / g``,
``phi_U = nabla_E tan L / g - eps_E / (W cos L)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from align.earth import OMEGA_IE, radii
from align.messages import ImuSample
from align.rotations import rotation_matrix_from_rotvec
from align.strapdown import NavState
from align.units import DEG


def _triad(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Orthonormal columns ``[t1, t2, t3]`` from a primary u1 and a secondary u2."""
    t1 = u1 / np.linalg.norm(u1)
    t2 = np.cross(u1, u2)
    t2 = t2 / np.linalg.norm(t2)
    return np.column_stack((t1, t2, np.cross(t1, t2)))


def coarse_align_from_means(f_b: np.ndarray, omega_ib_b: np.ndarray, lat: float) -> np.ndarray:
    """``C_b_n`` (3, 3) from the mean specific force and angular rate at rest.

    f_b        : (3,) m/s^2, mean specific force in b (+g along up at rest)
    omega_ib_b : (3,) rad/s, mean angular rate in b (Earth rate at rest)
    lat        : rad, geodetic latitude (|lat| well below 90 deg: heading needs the
                 horizontal Earth rate ``W cos L``)
    Only directions matter: the magnitudes of g and of the Earth rate are not used.
    """
    f_n = np.array([0.0, 0.0, 1.0])
    w_n = np.array([0.0, OMEGA_IE * np.cos(lat), OMEGA_IE * np.sin(lat)])
    T_n = _triad(f_n, w_n)
    T_b = _triad(np.asarray(f_b, dtype=float), np.asarray(omega_ib_b, dtype=float))
    return T_n @ T_b.T


def coarse_align(samples: Sequence[ImuSample], lat: float, t0: float | None = None) -> np.ndarray:
    """``C_b_n`` (3, 3) from a static period of IMU increments.

    samples : consecutive :class:`~align.messages.ImuSample` taken at rest
    lat     : rad, geodetic latitude
    t0      : s, start of the first sample's interval; default: one mean interval
              before the first time stamp
    """
    if len(samples) < 2 and t0 is None:
        raise ValueError("need at least two samples (or t0) to know the period")
    dtheta = np.sum([s.dtheta_b for s in samples], axis=0)
    dv = np.sum([s.dv_b for s in samples], axis=0)
    t_end = samples[-1].t
    if t0 is None:
        t0 = samples[0].t - (t_end - samples[0].t) / (len(samples) - 1)
    T = t_end - t0
    return coarse_align_from_means(dv / T, dtheta / T, lat)


def perturbed_attitude(C_b_n_true: np.ndarray, phi_n: np.ndarray) -> np.ndarray:
    """The computed attitude with misalignment ``phi_n`` (3,), rad, ENU.

    Exact (nonlinear) form of ``C_b_n' = (I - [phi x]) C_b_n``:
    ``C_b_n' = exp(-[phi x]) C_b_n``, so that the correction
    ``exp([phi x]) C_b_n'`` of ``align/__init__`` returns the truth exactly. Used for the
    paper's "given coarse error" protocol (e.g. 1 deg about each axis).
    """
    return rotation_matrix_from_rotvec(-np.asarray(phi_n, dtype=float)) @ C_b_n_true


def given_coarse_alignment(
    truth: NavState, phi_n: np.ndarray, position_error_m: float, bearing: float
) -> NavState:
    """The coarse-error protocol of simulation studies: the true navigation state with the
    attitude rotated by ``phi_n`` (3,) rad about E, N, U, the horizontal position moved
    ``position_error_m`` towards ``bearing`` (rad, clockwise from north), velocity exact
    (the car stands still)."""
    d_e = position_error_m * math.sin(bearing)
    d_n = position_error_m * math.cos(bearing)
    R_M, R_N = radii(truth.lat)
    return NavState(
        t=truth.t,
        C_b_n=perturbed_attitude(truth.C_b_n, phi_n),
        v_n=np.array(truth.v_n, dtype=float),
        lat=truth.lat + d_n / (R_M + truth.h),
        lon=truth.lon + d_e / ((R_N + truth.h) * math.cos(truth.lat)),
        h=truth.h,
    )


def static_coarse_alignment(
    samples: Sequence[ImuSample], lat: float, lon: float, h: float
) -> NavState:
    """The analytic coarse alignment on IMU samples taken at rest, at rest (v = 0) at the
    given position (rad, rad, m: what a user enters); the fine alignment starts at the
    last sample's time."""
    if len(samples) < 2:
        raise ValueError("static coarse alignment needs at least two IMU samples")
    return NavState(samples[-1].t, coarse_align(samples, lat), np.zeros(3), lat, lon, h)


def static_coarse_accuracy(
    accel_bias_sigma_g: float,
    accel_vrw_g_per_sqrt_hz: float,
    gyro_drift_sigma_deg_per_h: float,
    gyro_arw_deg_per_sqrt_h: float,
    duration_s: float,
    lat: float,
) -> tuple[float, float]:
    """1-sigma (level, heading) accuracy, rad, of :func:`coarse_align` over ``duration_s``.

    Level ~ (accelerometer bias + VRW averaged over the period) / g; heading ~ (gyro drift
    + ARW averaged over the period) / (omega_ie cos L), from the first-order errors in the
    module docstring.
    """
    level = accel_bias_sigma_g + accel_vrw_g_per_sqrt_hz / math.sqrt(duration_s)
    drift = (
        (gyro_drift_sigma_deg_per_h + gyro_arw_deg_per_sqrt_h * 60.0 / math.sqrt(duration_s))
        * DEG
        / 3600.0
    )
    return level, drift / (OMEGA_IE * math.cos(lat))


REST_MAX_SPEED_MPS = 0.3  # 1 s mean speed reading above this: the car moves (radar noise
# of 0.1 m/s at 50 Hz averages to 0.014 m/s over a second)
REST_MAX_RATE = math.radians(0.5)  # rad/s, 1 s mean body rate: 100 times the Earth rate
REST_MAX_FORCE_CHANGE = 0.2  # m/s^2 between 1 s means of the specific force: accelerating


def motion_at_rest(
    samples: Sequence[ImuSample], speeds: Sequence[tuple[float, float]]
) -> str | None:
    """Why the period of ``samples`` (and speed readings ``(t, m/s)``) is not at rest, or
    None. The static coarse alignment takes gravity and the Earth rate from the means; a
    car that turns or accelerates meanwhile tilts and turns them, silently."""
    if speeds:
        ts, vs = np.array(speeds, dtype=float).T
        for second in np.unique(np.floor(ts)):
            v = float(np.mean(vs[np.floor(ts) == second]))
            if abs(v) > REST_MAX_SPEED_MPS:
                return (
                    f"mean speed {v:.2f} m/s in the second from t = {second:.0f} s (at "
                    f"rest: below {REST_MAX_SPEED_MPS} m/s)"
                )
    if len(samples) < 2:
        return None
    t = np.array([s.t for s in samples])
    dtheta = np.array([s.dtheta_b for s in samples])
    dv = np.array([s.dv_b for s in samples])
    edges = np.arange(t[0], t[-1] + 1e-9, 1.0)
    f_means = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (t > lo) & (t <= hi)
        if sel.sum() < 2:
            continue
        rate = np.linalg.norm(dtheta[sel].sum(axis=0)) / (hi - lo)
        if rate > REST_MAX_RATE:
            return (
                f"body rate {math.degrees(rate):.2f} deg/s around t = {hi:.1f} s (at rest: "
                f"below {math.degrees(REST_MAX_RATE):.1f} deg/s)"
            )
        f_means.append(dv[sel].sum(axis=0) / (hi - lo))
    if len(f_means) >= 2:
        change = float(np.max(np.linalg.norm(np.array(f_means) - f_means[0], axis=1)))
        if change > REST_MAX_FORCE_CHANGE:
            return (
                f"specific force changed by {change:.2f} m/s^2 (at rest: below "
                f"{REST_MAX_FORCE_CHANGE} m/s^2)"
            )
    return None
