"""The 26-state error model of the SINS + gyro/radar dead-reckoning pair (paper section 4).

State vector (named slices below)::

    PHI    0:3   SINS misalignment phi, ENU, rad: C_b_n' = (I - [phi x]) C_b_n
    DV     3:6   SINS velocity error, computed - true, ENU, m/s
    DPOS   6:9   SINS position error, computed - true: dlat (rad), dlon (rad), dh (m)
    EPS    9:12  residual gyro drift, b frame, rad/s: measured - compensation - true
    NABLA 12:15  residual accelerometer bias, b frame, m/s^2 (same sign convention)
    PHI_D 15:18  DR misalignment, same convention as PHI
    DPOS_D 18:21 DR position error dlat, dlon, dh (computed - true)
    ALPHA 21:24  residual installation angles of b against m, rad:
                 ``alpha_true - alpha_hat`` with ``C_b_m = rotation_matrix_from_rotvec(alpha)``
    DK    24     residual radar (or odometer) scale factor: speed used = (1 + dK) true speed
    BARO  25     residual barometer bias, m: the barometer reads h + b, ``b_true - b_hat``

Closed loop: every state is the *residual* after the feedback already applied, so the
aligner adds ``x[EPS]`` to its gyro compensation, ``x[ALPHA]`` to ``alpha_hat`` and
``x[DK]`` to ``dK_hat`` (the aligner ``x[BARO]`` to its barometer bias) and resets
them to zero.

The barometer bias is a state because it is not white: a first-order Markov process of
about 2 m over an hour drifts by about 1 m in ten minutes, a false climb of 2 mm/s,
which through the constraint (vertical speed = V times pitch) reads as 0.4' of pitch at
15 m/s. Folded into the height noise as if white, it moved the pitch and the forward
accelerometer bias by that much, at a sigma of a third of it.

The DR velocity error is algebraic (not a state). With the DR velocity
``v_D^n = C_b_n_D C_m_b_hat v_imu_m'`` (v_imu_m' from the compensated speed):

    dv_D^n = v^n x phi_D - C_b^n (v_imu_m x alpha) + dK V_s C_m^n e_y

where V_s is the speed at the sensor point. (The design notes write ``+ C_b^n (v^m x
alpha)``; that is the same expression for the opposite sign of alpha. The sign here is
the one the finite-difference tests confirm for ``alpha = alpha_true - alpha_hat``.)

Noise inputs w (G columns): gyro white noise (3, b), accelerometer white noise (3, b),
radar scale-factor Markov driving noise (1), radar speed white noise (1, along y_m),
barometer-bias Markov driving noise (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from align.earth import OMEGA_IE, gravity_f, omega_in_f, radii_f, radius_slopes_f
from align.rotations import skew
from compiled import jit

N_STATES = 26
PHI = slice(0, 3)
DV = slice(3, 6)
DPOS = slice(6, 9)
EPS = slice(9, 12)
NABLA = slice(12, 15)
PHI_D = slice(15, 18)
DPOS_D = slice(18, 21)
ALPHA = slice(21, 24)
DK = slice(24, 25)
I_DK = 24
BARO = slice(25, 26)
I_BARO = 25

STATE_NAMES: tuple[str, ...] = (
    "phi_E",
    "phi_N",
    "phi_U",
    "dv_E",
    "dv_N",
    "dv_U",
    "dlat",
    "dlon",
    "dh",
    "eps_x",
    "eps_y",
    "eps_z",
    "nabla_x",
    "nabla_y",
    "nabla_z",
    "phiD_E",
    "phiD_N",
    "phiD_U",
    "dlatD",
    "dlonD",
    "dhD",
    "alpha_x",
    "alpha_y",
    "alpha_z",
    "dK",
    "baro_bias",
)

N_NOISE = 9
W_GYRO = slice(0, 3)
W_ACCEL = slice(3, 6)
W_DK = 6
W_SPEED = 7
W_BARO = 8


class _Nav(Protocol):
    C_b_n: np.ndarray
    v_n: np.ndarray
    lat: float
    h: float


class _Dr(Protocol):
    C_b_n: np.ndarray
    lat: float
    h: float


@dataclass(frozen=True, slots=True)
class NoiseModel:
    """Continuous white-noise root PSDs of the filter model.

    gyro_arw        rad/s/sqrt(Hz)  (= rad/sqrt(s))
    accel_vrw       m/s^2/sqrt(Hz)
    dk_sigma        steady-state sigma of the scale-factor Markov process (-)
    dk_tau          its correlation time, s
    speed_psd       root PSD of the speed white noise as it enters the DR position,
                    m/s/sqrt(Hz) (= sigma_speed / sqrt(speed rate))
    baro_sigma      steady-state sigma of the barometer-bias Markov process, m
    baro_tau        its correlation time, s
    """

    gyro_arw: float
    accel_vrw: float
    dk_sigma: float
    dk_tau: float
    speed_psd: float
    baro_sigma: float = 0.0
    baro_tau: float = math.inf


# --- the model, in the numpy subset that numba compiles -----------------------------------
# One implementation: with compiled.ENABLED these functions are compiled (the
# aligner calls the fillers from its compiled filter step), otherwise they run as plain
# numpy. No ``@`` inside (numba would need scipy's BLAS for it): ``_mm``/``_mv`` are
# the 3x3 products. Block offsets are ints because numba cannot freeze slice globals.

_PHI, _DV, _DPOS, _EPS, _NABLA, _PHI_D, _DPOS_D, _ALPHA = 0, 3, 6, 9, 12, 15, 18, 21

_skew = jit(skew)


@jit
def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for 3x3 matrices."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


@jit
def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``A @ v`` for a 3x3 matrix and a 3-vector."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]
    return out


@jit
def _geometry(lat: float, h: float) -> tuple[float, float, float, float, float]:
    R_M, R_N = radii_f(lat)
    return R_M + h, R_N + h, np.sin(lat), np.cos(lat), np.tan(lat)


@jit
def _rate_partials(
    lat: float, h: float, v_n: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """omega_ie_n, omega_en_n and the partials of omega_en_n.

    Returns (w_ie, w_en, M_v, d_lat, d_h): ``d omega_en = M_v dv + d_lat dlat + d_h dh``
    (the latitude slope of R_M, R_N included).
    """
    Rm, Rn, _, cL, tL = _geometry(lat, h)
    dRm, dRn = radius_slopes_f(lat)
    vE, vN = v_n[0], v_n[1]
    wie_n, wie_u, wen_e, wen_n, wen_u, _, _, _ = omega_in_f(lat, h, vE, vN)
    w_ie = np.array([0.0, wie_n, wie_u])
    w_en = np.array([wen_e, wen_n, wen_u])
    M_v = np.array([[0.0, -1.0 / Rm, 0.0], [1.0 / Rn, 0.0, 0.0], [tL / Rn, 0.0, 0.0]])
    d_lat_en = np.array(
        [vN * dRm / Rm**2, -vE * dRn / Rn**2, vE / (Rn * cL * cL) - vE * tL * dRn / Rn**2]
    )
    d_h_en = np.array([vN / Rm**2, -vE / Rn**2, -vE * tL / Rn**2])
    return w_ie, w_en, M_v, d_lat_en, d_h_en


@jit
def _position_rows(lat: float, h: float, v_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Partials of [dlat/dt, dlon/dt, dh/dt] wrt velocity (3x3) and [lat, lon, h] (3x3)."""
    Rm, Rn, _, cL, tL = _geometry(lat, h)
    dRm, dRn = radius_slopes_f(lat)
    vE, vN = v_n[0], v_n[1]
    A_v = np.array([[0.0, 1.0 / Rm, 0.0], [1.0 / (Rn * cL), 0.0, 0.0], [0.0, 0.0, 1.0]])
    A_p = np.array(
        [
            [-vN * dRm / Rm**2, 0.0, -vN / Rm**2],
            [vE / (Rn * cL) * (tL - dRn / Rn), 0.0, -vE / (Rn**2 * cL)],
            [0.0, 0.0, 0.0],
        ]
    )
    return A_v, A_p


@jit
def _lever_arm_alpha_partial(
    omega_nb_m: np.ndarray, r_sensor_m: np.ndarray, r_imu_m: np.ndarray
) -> np.ndarray:
    E_y = np.zeros((3, 3))
    E_y[1, 1] = 1.0
    return _mm(_mm(E_y, _skew(r_sensor_m)) - _skew(r_imu_m), _skew(omega_nb_m))


def _f3(v: object) -> np.ndarray:
    """A C-contiguous float64 copy-if-needed: one compiled signature for every caller."""
    return np.ascontiguousarray(v, dtype=np.float64)


def lever_arm_alpha_partial(
    omega_nb_m: np.ndarray, r_sensor_m: np.ndarray, r_imu_m: np.ndarray
) -> np.ndarray:
    """Partial (3x3) of the lever-arm velocity ``v_imu_m`` wrt alpha.

    The rate in m is ``C_b_m_hat omega_nb_b``, so an installation error turns it too:
    ``d omega_m = [omega_m x] alpha``, ``d v_imu_m = (e_y e_y^T [r_s x] - [r_i x])
    [omega_m x] alpha``. About 1 % of the direct term at 0.1 rad/s and 2.5 m.
    """
    return _lever_arm_alpha_partial(_f3(omega_nb_m), _f3(r_sensor_m), _f3(r_imu_m))


@jit
def _dr_velocity_error_partials(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    lever_alpha: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d_phi = _skew(v_n)
    # the installation turns v_imu_m before C_b_n: both terms carry C_m_n = C_b_n C_m_b
    d_alpha = _mm(_mm(C_b_n, C_m_b), lever_alpha - _skew(v_imu_m))
    d_dk = speed * _mv(C_b_n, C_m_b[:, 1])
    return d_phi, d_alpha, d_dk


def dr_velocity_error_partials(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    lever_alpha: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Partials of the DR velocity error dv_D^n wrt phi_D (3x3), alpha (3x3), dK (3,).

    ``v_n``: DR velocity of the IMU point, ENU; ``v_imu_m``: the same in m; ``speed``: the
    speed at the sensor point (what dK scales); ``C_m_b``: m to b (current estimate);
    ``lever_alpha``: :func:`lever_arm_alpha_partial` (None: lever-arm term neglected).
    """
    lever = np.zeros((3, 3)) if lever_alpha is None else _f3(lever_alpha)
    return _dr_velocity_error_partials(
        _f3(C_b_n), _f3(v_n), _f3(v_imu_m), float(speed), _f3(C_m_b), lever
    )


@jit
def fill_F(
    F: np.ndarray,
    C: np.ndarray,
    v: np.ndarray,
    lat: float,
    h: float,
    f_n: np.ndarray,
    C_D: np.ndarray,
    latD: float,
    hD: float,
    v_dr_n: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    tau_dk: float,
    lever_alpha: np.ndarray,
    tau_baro: float,
) -> None:
    """Write F (26, 26) in place; see :func:`F_matrix` (C, v, lat, h: SINS; C_D, latD,
    hD: DR; every array C-contiguous float64)."""
    F[:, :] = 0.0
    w_ie, w_en, M_v, d_lat_en, d_h_en = _rate_partials(lat, h, v)
    sL, cL = np.sin(lat), np.cos(lat)
    d_lat_ie = np.array([0.0, -OMEGA_IE * sL, OMEGA_IE * cL])
    w_in = w_ie + w_en

    # attitude: dphi/dt = phi x w_in + d(w_in) - C eps
    F[_PHI : _PHI + 3, _PHI : _PHI + 3] = -_skew(w_in)
    F[_PHI : _PHI + 3, _DV : _DV + 3] = M_v
    F[_PHI : _PHI + 3, 6] = d_lat_ie + d_lat_en
    F[_PHI : _PHI + 3, 8] = d_h_en
    F[_PHI : _PHI + 3, _EPS : _EPS + 3] = -C

    # velocity: f x phi + v x (2 dw_ie + dw_en) - (2 w_ie + w_en) x dv + C nabla + dg
    Sv = _skew(v)
    F[_DV : _DV + 3, _PHI : _PHI + 3] = _skew(f_n)
    F[_DV : _DV + 3, _DV : _DV + 3] = _mm(Sv, M_v) - _skew(2.0 * w_ie + w_en)
    F[_DV : _DV + 3, 6] = _mv(Sv, 2.0 * d_lat_ie + d_lat_en)
    F[_DV : _DV + 3, 8] = _mv(Sv, d_h_en)
    # normal gravity g_n = [0, 0, -g(lat, h)]: central differences of the Earth model
    dg_dlat = (gravity_f(lat + 1e-5, h) - gravity_f(lat - 1e-5, h)) / 2e-5
    dg_dh = (gravity_f(lat, h + 1.0) - gravity_f(lat, h - 1.0)) / 2.0
    F[5, 6] -= dg_dlat
    F[5, 8] -= dg_dh
    F[_DV : _DV + 3, _NABLA : _NABLA + 3] = C

    A_v, A_p = _position_rows(lat, h, v)
    F[_DPOS : _DPOS + 3, _DV : _DV + 3] = A_v
    F[_DPOS : _DPOS + 3, _DPOS : _DPOS + 3] = A_p

    # DR: same gyros; its velocity error is algebraic in phi_D, alpha, dK
    w_ie_D, w_en_D, M_vD, d_lat_enD, d_h_enD = _rate_partials(latD, hD, v_dr_n)
    sLD, cLD = np.sin(latD), np.cos(latD)
    d_lat_ieD = np.array([0.0, -OMEGA_IE * sLD, OMEGA_IE * cLD])
    J_phi, J_alpha, J_dk = _dr_velocity_error_partials(
        C_D, v_dr_n, v_imu_m, speed, C_m_b, lever_alpha
    )

    F[_PHI_D : _PHI_D + 3, _PHI_D : _PHI_D + 3] = -_skew(w_ie_D + w_en_D) + _mm(M_vD, J_phi)
    F[_PHI_D : _PHI_D + 3, _ALPHA : _ALPHA + 3] = _mm(M_vD, J_alpha)
    F[_PHI_D : _PHI_D + 3, I_DK] = _mv(M_vD, J_dk)
    F[_PHI_D : _PHI_D + 3, 18] = d_lat_ieD + d_lat_enD
    F[_PHI_D : _PHI_D + 3, 20] = d_h_enD
    F[_PHI_D : _PHI_D + 3, _EPS : _EPS + 3] = -C_D

    A_vD, A_pD = _position_rows(latD, hD, v_dr_n)
    F[_DPOS_D : _DPOS_D + 3, _PHI_D : _PHI_D + 3] = _mm(A_vD, J_phi)
    F[_DPOS_D : _DPOS_D + 3, _ALPHA : _ALPHA + 3] = _mm(A_vD, J_alpha)
    F[_DPOS_D : _DPOS_D + 3, I_DK] = _mv(A_vD, J_dk)
    F[_DPOS_D : _DPOS_D + 3, _DPOS_D : _DPOS_D + 3] = A_pD

    F[I_DK, I_DK] = -1.0 / tau_dk
    F[I_BARO, I_BARO] = -1.0 / tau_baro


def F_matrix(
    nav: _Nav,
    dr: _Dr,
    f_n: np.ndarray,
    v_dr_n: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    tau_dk: float,
    lever_alpha: np.ndarray | None = None,
    tau_baro: float = math.inf,
) -> np.ndarray:
    """Continuous-time system matrix F, shape (26, 26), of ``dx/dt = F x + G w``.

    nav     SINS state (C_b_n, v_n, lat, h); dr: DR state (C_b_n, lat, h)
    f_n     specific force in n, m/s^2 (mean over the interval)
    v_dr_n  DR velocity of the IMU point in n, m/s; v_imu_m: the same in m
    speed   aiding speed at the sensor point, m/s; C_m_b: current m-to-b estimate
    tau_dk  scale-factor correlation time, s; tau_baro: the barometer bias's
    lever_alpha  :func:`lever_arm_alpha_partial` of the current rate and lever arms
                 (None: the lever-arm term is neglected)
    """
    F = np.empty((N_STATES, N_STATES))
    lever = np.zeros((3, 3)) if lever_alpha is None else _f3(lever_alpha)
    fill_F(
        F,
        _f3(nav.C_b_n),
        _f3(nav.v_n),
        float(nav.lat),
        float(nav.h),
        _f3(f_n),
        _f3(dr.C_b_n),
        float(dr.lat),
        float(dr.h),
        _f3(v_dr_n),
        _f3(v_imu_m),
        float(speed),
        _f3(C_m_b),
        float(tau_dk),
        lever,
        float(tau_baro),
    )
    return F


@jit
def fill_G(
    G: np.ndarray, C: np.ndarray, C_D: np.ndarray, latD: float, hD: float, C_m_b: np.ndarray
) -> None:
    """Write G (26, 9) in place; see :func:`G_matrix` (C: SINS, C_D: DR attitude)."""
    G[:, :] = 0.0
    G[_PHI : _PHI + 3, 0:3] = -C  # W_GYRO
    G[_PHI_D : _PHI_D + 3, 0:3] = -C_D
    G[_DV : _DV + 3, 3:6] = C  # W_ACCEL
    G[I_DK, W_DK] = 1.0
    G[I_BARO, W_BARO] = 1.0
    A_vD, _ = _position_rows(latD, hD, np.zeros(3))
    G[_DPOS_D : _DPOS_D + 3, W_SPEED] = _mv(A_vD, _mv(C_D, C_m_b[:, 1]))


def G_matrix(nav: _Nav, dr: _Dr, dr_C_m_b: np.ndarray) -> np.ndarray:
    """Noise input matrix G, shape (26, 9), for the inputs listed in the module docstring.

    Gyro noise is the same physical noise in both navigators, so it drives phi and
    phi_D through the same columns (their difference carries none of it).
    """
    G = np.empty((N_STATES, N_NOISE))
    fill_G(G, _f3(nav.C_b_n), _f3(dr.C_b_n), float(dr.lat), float(dr.h), _f3(dr_C_m_b))
    return G


def Q_matrix(noise: NoiseModel) -> np.ndarray:
    """Continuous white-noise PSD matrix, shape (9, 9), for G_matrix's inputs."""
    q = np.empty(N_NOISE)
    q[W_GYRO] = noise.gyro_arw**2
    q[W_ACCEL] = noise.accel_vrw**2
    q[W_DK] = 2.0 * noise.dk_sigma**2 / noise.dk_tau
    q[W_SPEED] = noise.speed_psd**2
    q[W_BARO] = 2.0 * noise.baro_sigma**2 / noise.baro_tau
    return np.diag(q)


def discretize(F: np.ndarray, GQGt: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition ``Phi`` (second-order series) and ``Qd`` (trapezoidal) over ``dt``.

    Accurate while ``|F| dt << 1``: here |F| is at most a few 1e-3 1/s (Schuler, Earth
    rate, 1/tau), so at the 0.1 s update interval the neglected terms are ~1e-9.
    """
    Fdt = F * dt
    Phi = np.eye(F.shape[0]) + Fdt + 0.5 * (Fdt @ Fdt)
    Qd = 0.5 * dt * (Phi @ GQGt @ Phi.T + GQGt)
    return Phi, 0.5 * (Qd + Qd.T)
