"""Every block of F against finite differences of the nonlinear SINS and DR mechanizations.

A nominal and a perturbed pair (SINS, DR) are propagated with the same IMU increments by
:func:`sins_update` and :func:`dr_update`; the difference of the two, expressed in the
error convention of :mod:`align.error_model`, must match ``Phi dx`` with Phi the product
of the discretized ``Phi(F, dt)`` along the nominal trajectory. One column block is perturbed at a
time, so
each (row block, column block) of F is checked on its own.
"""

from __future__ import annotations

import numpy as np
import pytest

from align import error_model as em
from align.dead_reckoning import DRState, dr_update, imu_velocity_m_from_speed
from align.rotations import (
    C_b_n_from_euler,
    rotation_matrix_from_rotvec,
    rotvec_from_rotation_matrix,
)
from align.strapdown import NavState, sins_update

LAT0 = np.radians(34.0)
G0 = 9.79
DT = 0.01
N_STEPS = 100  # 1 s: long enough for Earth-rate-size couplings to stand above rounding
R_IMU = np.array([0.1, 1.35, 0.3])
R_SENSOR = np.array([0.0, 2.5, 0.2])
ALPHA_TRUE = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)

# (yaw, pitch, speed along y_m, omega_nb_b, extra specific force in b)
OPERATING_POINTS = {
    "stationary": (0.3, 0.0, 0.0, np.zeros(3), np.zeros(3)),
    "east": (-np.pi / 2, 0.0, 15.0, np.zeros(3), np.array([0.0, 0.5, 0.0])),
    "north": (0.0, 0.0, 15.0, np.zeros(3), np.array([0.0, -0.3, 0.0])),
    "turning": (0.7, 0.0, 12.0, np.array([0.0, 0.0, 0.1]), np.array([-1.2, 0.0, 0.0])),
    "climbing": (2.0, 0.08, 10.0, np.array([0.002, 0.0, 0.0]), np.array([0.0, 0.8, 0.0])),
}

# sizes of the injected errors, one block at a time (small enough for second order
# terms to stay ~1e-4 of the first-order ones)
DX = {
    "PHI": np.array([1e-4, -2e-4, 3e-4]),
    "DV": np.array([0.01, -0.02, 0.015]),
    "DPOS": np.array([2e-6, -3e-6, 5.0]),
    "EPS": np.array([1e-5, -2e-5, 1.5e-5]),
    "NABLA": np.array([1e-3, -2e-3, 1.5e-3]),
    "PHI_D": np.array([2e-4, 1e-4, -3e-4]),
    "DPOS_D": np.array([-2e-6, 3e-6, -4.0]),
    "ALPHA": np.array([1e-3, 2e-3, -1.5e-3]),
    "DK": np.array([2e-3]),
}
# row groups of one unit each, with their rounding floor after 100 steps (states of
# size 1 rad, 15 m/s, 0.6 rad, 400 m carry ~1e-16 relative rounding per step)
ROW_GROUPS = {
    "phi": (slice(0, 3), 1e-13),
    "dv": (slice(3, 6), 1e-11),
    "dlat_dlon": (slice(6, 8), 1e-14),
    "dh": (slice(8, 9), 1e-10),
    "phi_D": (slice(15, 18), 1e-13),
    "dlat_dlon_D": (slice(18, 20), 1e-14),
    "dh_D": (slice(20, 21), 1e-10),
}
# the mechanization integrates with mid-interval / trapezoidal rules while F is the
# continuous model sampled per step: their difference is O(dt * rate) ~ 1e-3 relative
RTOL = 1e-2


def _errors(nav_c, dr_c, nav_t, dr_t) -> np.ndarray:
    """Error vector (computed - true) in the convention of align.error_model, rows 0:21."""
    e = np.zeros(em.N_STATES)
    e[em.PHI] = -rotvec_from_rotation_matrix(nav_c.C_b_n @ nav_t.C_b_n.T)
    e[em.DV] = nav_c.v_n - nav_t.v_n
    e[em.DPOS] = [nav_c.lat - nav_t.lat, nav_c.lon - nav_t.lon, nav_c.h - nav_t.h]
    e[em.PHI_D] = -rotvec_from_rotation_matrix(dr_c.C_b_n @ dr_t.C_b_n.T)
    e[em.DPOS_D] = [dr_c.lat - dr_t.lat, dr_c.lon - dr_t.lon, dr_c.h - dr_t.h]
    return e


def _initial(op):
    yaw, pitch, speed, omega_b, _ = op
    C = C_b_n_from_euler(pitch, 0.0, yaw)
    C_b_m = rotation_matrix_from_rotvec(ALPHA_TRUE)
    v_m = imu_velocity_m_from_speed(speed, C_b_m @ omega_b, R_SENSOR, R_IMU)
    v_n = C @ C_b_m.T @ v_m
    nav = NavState(0.0, C, v_n, LAT0, np.radians(108.0), 400.0)
    dr = DRState(0.0, C.copy(), LAT0, np.radians(108.0), 400.0)
    return nav, dr


def _perturb(nav, dr, dx):
    C = rotation_matrix_from_rotvec(-dx[em.PHI]) @ nav.C_b_n
    p = dx[em.DPOS]
    nav_c = NavState(nav.t, C, nav.v_n + dx[em.DV], nav.lat + p[0], nav.lon + p[1], nav.h + p[2])
    pd = dx[em.DPOS_D]
    C_D = rotation_matrix_from_rotvec(-dx[em.PHI_D]) @ dr.C_b_n
    dr_c = DRState(dr.t, C_D, dr.lat + pd[0], dr.lon + pd[1], dr.h + pd[2])
    return nav_c, dr_c


def _run(op, dx):
    """Propagate nominal and perturbed; return (e(T), Phi(T))."""
    _, _, speed, omega_b, a_b = op
    nav, dr = _initial(op)
    nav_c, dr_c = _perturb(nav, dr, dx)
    C_b_m_hat = rotation_matrix_from_rotvec(ALPHA_TRUE)  # nominal: installation known
    C_b_m_hat_c = rotation_matrix_from_rotvec(ALPHA_TRUE - dx[em.ALPHA])
    speed_c = (1.0 + dx[em.I_DK]) * speed
    eps, nabla = dx[em.EPS], dx[em.NABLA]
    f_b = nav.C_b_n.T @ np.array([0.0, 0.0, G0]) + a_b
    dth = omega_b * DT
    dvb = f_b * DT
    prev_t, prev_v = np.zeros(3), np.zeros(3)
    prev_tc, prev_vc = np.zeros(3), np.zeros(3)
    Phi = np.eye(em.N_STATES)
    for _ in range(N_STEPS):
        dth_c = dth + eps * DT
        dvb_c = dvb + nabla * DT
        v_m = imu_velocity_m_from_speed(speed, C_b_m_hat @ omega_b, R_SENSOR, R_IMU)
        v_m_c = imu_velocity_m_from_speed(speed_c, C_b_m_hat_c @ omega_b, R_SENSOR, R_IMU)
        v_dr = dr.C_b_n @ C_b_m_hat.T @ v_m
        v_dr_c = dr_c.C_b_n @ C_b_m_hat_c.T @ v_m_c
        lever = em.lever_arm_alpha_partial(C_b_m_hat @ omega_b, R_SENSOR, R_IMU)
        F = em.F_matrix(nav, dr, nav.C_b_n @ f_b, v_dr, v_m, speed, C_b_m_hat.T, 1e12, lever)
        Phi = em.discretize(F, np.zeros_like(F), DT)[0] @ Phi
        nav = sins_update(nav, dth, dvb, prev_t, prev_v, DT)
        nav_c = sins_update(nav_c, dth_c, dvb_c, prev_tc, prev_vc, DT)
        dr = dr_update(dr, dth, prev_t, v_dr, DT)
        dr_c = dr_update(dr_c, dth_c, prev_tc, v_dr_c, DT)
        prev_t, prev_v, prev_tc, prev_vc = dth, dvb, dth_c, dvb_c
    return _errors(nav_c, dr_c, nav, dr), Phi


@pytest.mark.parametrize("op_name", list(OPERATING_POINTS))
@pytest.mark.parametrize("col", list(DX))
def test_F_block_against_mechanization(op_name: str, col: str) -> None:
    op = OPERATING_POINTS[op_name]
    dx = np.zeros(em.N_STATES)
    dx[getattr(em, col)] = DX[col]
    # central difference: the even-order terms of the nonlinear model cancel
    e_plus, Phi = _run(op, dx)
    e_minus, _ = _run(op, -dx)
    nav_part = np.arange(em.N_STATES) < 21
    inc_nl = 0.5 * (e_plus - e_minus) - np.where(nav_part, dx, 0.0)
    inc_lin = Phi @ dx - np.where(nav_part, dx, 0.0)
    for row, (s, atol) in ROW_GROUPS.items():
        nl, lin = inc_nl[s], inc_lin[s]
        tol = RTOL * np.max(np.abs(lin)) + atol
        assert np.all(np.abs(nl - lin) <= tol), (
            f"{op_name}: F[{row}, {col}]: nonlinear {nl} vs linear {lin}"
        )


def test_dk_is_first_order_markov() -> None:
    nav, dr = _initial(OPERATING_POINTS["north"])
    F = em.F_matrix(nav, dr, np.zeros(3), np.zeros(3), np.zeros(3), 0.0, np.eye(3), 300.0)
    assert F[em.I_DK, em.I_DK] == pytest.approx(-1.0 / 300.0)
    noise = em.NoiseModel(1e-6, 1e-4, 1e-3, 300.0, 0.01)
    Q = em.Q_matrix(noise)
    # steady state of dK: q / (2/tau) = sigma^2
    assert Q[em.W_DK, em.W_DK] * 300.0 / 2.0 == pytest.approx(1e-6)


def test_baro_bias_is_first_order_markov() -> None:
    nav, dr = _initial(OPERATING_POINTS["north"])
    F = em.F_matrix(
        nav, dr, np.zeros(3), np.zeros(3), np.zeros(3), 0.0, np.eye(3), 300.0, tau_baro=3600.0
    )
    assert F[em.I_BARO, em.I_BARO] == pytest.approx(-1.0 / 3600.0)
    # decoupled: nothing else drives it, it drives nothing (it enters through H only)
    assert np.count_nonzero(F[em.I_BARO]) == 1 and np.count_nonzero(F[:, em.I_BARO]) == 1
    G = em.G_matrix(nav, dr, np.eye(3))
    assert G[em.I_BARO, em.W_BARO] == 1.0 and np.count_nonzero(G[:, em.W_BARO]) == 1
    Q = em.Q_matrix(em.NoiseModel(1e-6, 1e-4, 1e-3, 300.0, 0.01, 2.0, 3600.0))
    assert Q[em.W_BARO, em.W_BARO] * 3600.0 / 2.0 == pytest.approx(4.0)  # sigma^2 = 4 m^2


def test_discretize_matches_matrix_exponential() -> None:
    from scipy.linalg import expm

    nav, dr = _initial(OPERATING_POINTS["turning"])
    F = em.F_matrix(
        nav, dr, np.array([0.3, -1.0, 9.8]), nav.v_n, np.array([0, 12.0, 0]), 12.0, np.eye(3), 300.0
    )
    Phi, _ = em.discretize(F, np.zeros_like(F), 0.1)
    # compare in units of typical error sizes (rad, m/s, rad, m, rad/s, m/s^2, ..., -),
    # where the third-order remainder |F dt|^3 / 6 of the series is < 1e-6
    D = np.array(
        [1e-3] * 3
        + [0.1] * 3
        + [1e-6, 1e-6, 10.0]
        + [1e-7] * 3
        + [1e-3] * 3
        + [1e-3] * 3
        + [1e-6, 1e-6, 10.0]
        + [1e-3] * 3
        + [1e-3]
        + [1.0]
    )
    scaled = (Phi - expm(F * 0.1)) * D[None, :] / D[:, None]
    np.testing.assert_allclose(scaled, 0.0, atol=1e-6)


def test_compiled_F_and_G_match_the_interpreted_code() -> None:
    """fill_F / fill_G are one implementation: numba-compiled against the same source run
    by Python (the ALIGN_NUMBA=0 path), at the turning point with lever arm and alpha."""
    import compiled

    if not compiled.ENABLED:
        pytest.skip("numba switched off: only the interpreted code exists")
    nav, dr = _initial(OPERATING_POINTS["turning"])
    C_b_m = rotation_matrix_from_rotvec(ALPHA_TRUE)
    omega_m = C_b_m @ np.array([0.01, -0.02, 0.1])
    v_m = imu_velocity_m_from_speed(12.0, omega_m, R_SENSOR, R_IMU)
    lever = em.lever_arm_alpha_partial(omega_m, R_SENSOR, R_IMU)
    args = (
        np.ascontiguousarray(nav.C_b_n),
        nav.v_n,
        nav.lat,
        nav.h,
        np.array([0.3, -1.0, 9.8]),
        np.ascontiguousarray(dr.C_b_n),
        dr.lat + 1e-6,
        dr.h + 2.0,
        nav.v_n + 0.01,
        v_m,
        12.0,
        np.ascontiguousarray(C_b_m.T),
        300.0,
        lever,
        3600.0,
    )
    n, k = em.N_STATES, em.N_NOISE
    F_c, F_p = np.zeros((n, n)), np.zeros((n, n))
    em.fill_F(F_c, *args)
    em.fill_F.py_func(F_p, *args)
    # same operations in the same order; only libm sin/cos/tan may differ by an ulp
    np.testing.assert_allclose(F_c, F_p, rtol=1e-9, atol=0.0)
    assert np.count_nonzero(F_p) > 100  # the check covers the filled blocks
    G_c, G_p = np.zeros((n, k)), np.zeros((n, k))
    em.fill_G(G_c, args[0], args[5], args[6], args[7], args[11])
    em.fill_G.py_func(G_p, args[0], args[5], args[6], args[7], args[11])
    np.testing.assert_allclose(G_c, G_p, rtol=1e-9, atol=0.0)
