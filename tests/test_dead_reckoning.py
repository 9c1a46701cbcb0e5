"""Dead reckoning on analytic level motion with exact radar speed; lever arms."""

from __future__ import annotations

import numpy as np
import pytest

from align import earth
from align import rotations as R
from align.aligner import Aligner
from align.aligner_config import AlignerConfig
from align.dead_reckoning import (
    DeadReckoning,
    DRState,
    dr_update,
    imu_velocity_m_from_speed,
    transport_turn_bound,
)
from align.error_model import PHI_D
from align.messages import ImuSample
from align.strapdown import NavState
from align.unmodelled_noise import add_dr_turn

ARCSEC = np.radians(1.0 / 3600.0)
LAT0, LON0, H0 = np.radians(47.0), np.radians(8.0), 400.0


def simulate(
    V: float,
    r: float,
    alpha: np.ndarray,
    r_s: np.ndarray,
    r_i: np.ndarray,
    C_m_b_dr: np.ndarray,
    T: float = 30.0,
    dt: float = 0.01,
):
    """Level drive at speed V (rear axle) and yaw rate r; returns (DR, truth at T).

    Truth: yaw(t) = yaw0 + r t exactly; the IMU point integrated on the ellipsoid with
    RK4 of the curvilinear equations; gyro increments by Simpson's rule.
    """
    yaw0 = 0.3
    C_b_m = R.rotation_matrix_from_rotvec(alpha)
    w_nm_m = np.array([0.0, 0.0, r])

    def C_m_n(t: float) -> np.ndarray:
        return R.rot_z(yaw0 + r * t)

    def v_imu_n(t: float) -> np.ndarray:
        return C_m_n(t) @ (np.array([0.0, V, 0.0]) + np.cross(w_nm_m, r_i))

    def omega_ib_b(t: float, lat: float, h: float) -> np.ndarray:
        C_b_n = C_m_n(t) @ C_b_m
        w_in = earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v_imu_n(t))
        return C_b_m.T @ w_nm_m + C_b_n.T @ w_in

    def rates(t: float, p: np.ndarray) -> np.ndarray:
        return earth.geodetic_rates(p[0], p[2], v_imu_n(t))

    speed = V + np.cross(w_nm_m, r_s)[1]  # what the radar reads at its mounting point
    p = np.array([LAT0, LON0, H0])
    dr = DeadReckoning(DRState(0.0, C_m_n(0.0) @ C_b_m, *p), C_m_b_dr, r_s, r_i)
    n = round(T / dt)
    for k in range(n):
        t0, t1 = k * dt, (k + 1) * dt
        tm = 0.5 * (t0 + t1)
        # position needed for omega_in is slow: mid value of a half step is plenty
        k1 = rates(t0, p)
        k2 = rates(tm, p + 0.5 * dt * k1)
        k3 = rates(tm, p + 0.5 * dt * k2)
        k4 = rates(t1, p + dt * k3)
        p_new = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        pm = 0.5 * (p + p_new)
        dtheta = (
            dt
            / 6.0
            * (
                omega_ib_b(t0, p[0], p[2])
                + 4 * omega_ib_b(tm, pm[0], pm[2])
                + omega_ib_b(t1, p_new[0], p_new[2])
            )
        )
        dr.step(ImuSample(t1, dtheta, np.zeros(3)), speed)
        p = p_new
    return dr, p, C_m_n(n * dt) @ C_b_m


def horizontal_error_m(lat: float, lon: float, p: np.ndarray) -> np.ndarray:
    R_M, R_N = earth.radii(p[0])
    return np.array([(lon - p[1]) * (R_N + p[2]) * np.cos(p[0]), (lat - p[0]) * (R_M + p[2])])


@pytest.mark.slow
@pytest.mark.parametrize("r", [0.0, 0.1])
def test_dr_reproduces_analytic_straight_and_turn(r: float) -> None:
    alpha = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)
    r_s = np.array([0.5, 3.2, -0.4])
    r_i = np.array([0.2, 1.35, 0.6])
    C_m_b = R.rotation_matrix_from_rotvec(alpha).T
    dr, p, C_b_n = simulate(12.0, r, alpha, r_s, r_i, C_m_b)
    s = dr.state
    # 1 cm over 360 m: trapezoidal chord error on the 120 m circle is ~1e-5 m
    np.testing.assert_allclose(horizontal_error_m(s.lat, s.lon, p), 0.0, atol=1e-2)
    assert abs(s.h - p[2]) < 1e-2
    # attitude: gyro increments exact to Simpson's rule, 0.01 arcsec after 30 s
    err = R.rotvec_from_rotation_matrix(C_b_n @ s.C_b_n.T)
    assert np.linalg.norm(err) < 0.01 * ARCSEC


@pytest.mark.slow
def test_dr_installation_matrix_matters() -> None:
    # with C_m_b = I while the IMU is yawed by alpha_z against the vehicle, the DR drives
    # off sideways by alpha_z x distance (to the left of the track for alpha_z > 0)
    alpha = np.array([0.0, 0.0, np.radians(5.0 / 60.0)])
    V, T = 15.0, 30.0
    dr, p, _ = simulate(V, 0.0, alpha, np.zeros(3), np.zeros(3), np.eye(3), T=T)
    err = horizontal_error_m(dr.state.lat, dr.state.lon, p)
    left = R.rot_z(0.3) @ np.array([-1.0, 0.0, 0.0])  # vehicle's left, ENU
    # +-2 %: second-order terms (alpha^2) and the 1 cm integration budget
    assert err @ left[:2] == pytest.approx(alpha[2] * V * T, rel=0.02)


def test_lever_arm_in_a_turn() -> None:
    # 0.1 rad/s left turn, IMU 1.35 m ahead of the rear axle: 0.135 m/s to the left
    w = np.array([0.0, 0.0, 0.1])
    v = imu_velocity_m_from_speed(10.0, w, np.zeros(3), np.array([0.0, 1.35, 0.0]))
    np.testing.assert_allclose(v, [-0.135, 10.0, 0.0], atol=1e-15)
    # radar 0.8 m right of the axle centre reads V + r x 0.8 (outer side of a left turn)
    v2 = imu_velocity_m_from_speed(
        10.0 + 0.08, w, np.array([0.8, 2.0, 0.0]), np.array([0.0, 1.35, 0.0])
    )
    np.testing.assert_allclose(v2, v, atol=1e-14)
    # the constraint holds at the axle: the axle point has no lateral/vertical velocity
    np.testing.assert_allclose(
        imu_velocity_m_from_speed(10.0, np.array([0.02, -0.01, 0.1]), np.zeros(3), np.zeros(3)),
        [0.0, 10.0, 0.0],
        atol=1e-15,
    )


def test_pure_update_and_feedback_convention() -> None:
    s0 = DRState(0.0, R.C_b_n_from_euler(0.01, 0.02, 0.5), LAT0, LON0, H0)
    v_n = np.array([3.0, 4.0, 0.1])
    s1 = dr_update(s0, np.zeros(3), np.zeros(3), v_n, 1.0)
    R_M, R_N = earth.radii(LAT0)
    # 1 s at 5 m/s: latitude change v_N / (R_M + h), radii change negligible (1e-6 m)
    assert (s1.lat - LAT0) * (R_M + H0) == pytest.approx(4.0, abs=1e-5)
    assert (s1.lon - LON0) * (R_N + H0) * np.cos(LAT0) == pytest.approx(3.0, abs=1e-5)
    assert s1.h == pytest.approx(H0 + 0.1, abs=1e-12)

    dr = DeadReckoning(s0)
    phi = np.array([1e-3, -2e-3, 2e-2])
    dr.correct(phi, 1e-6, 2e-6, 1.5)
    s = dr.state
    np.testing.assert_allclose(s.C_b_n, R.rotation_matrix_from_rotvec(phi) @ s0.C_b_n, atol=1e-15)
    assert s.lat == pytest.approx(LAT0 - 1e-6, abs=1e-15)
    assert s.lon == pytest.approx(LON0 - 2e-6, abs=1e-15)
    assert s.h == pytest.approx(H0 - 1.5, abs=1e-12)


@pytest.mark.parametrize("dv_n", [(10.0, 0.0, 0.0), (0.0, -6.0, 0.0), (4.0, 3.0, 0.5)])
def test_transport_turn_bound_is_the_turn_a_wrong_dr_velocity_makes(dv_n) -> None:
    """Two DRs on the same gyro increments, one told a velocity wrong by ``dv_n`` for
    3 s (a slide's sideways metres per second): their attitudes part by the sum of the
    per-interval bounds, axis by axis (coherent, to first order)."""
    C0 = R.C_b_n_from_euler(0.01, 0.02, 0.5)
    v_true = np.array([1.0, 15.0, 0.0])
    v_wrong = v_true + np.asarray(dv_n)
    a = b = DRState(0.0, C0, LAT0, LON0, H0)
    dth = np.array([1e-4, -2e-4, 3e-3])
    bound = np.zeros(3)
    for _ in range(30):
        bound += transport_turn_bound(v_wrong - v_true, b.lat, b.h, 0.1)
        a = dr_update(a, dth, dth, v_true, 0.1)
        b = dr_update(b, dth, dth, v_wrong, 0.1)
    turn = np.abs(R.rotvec_from_rotation_matrix(b.C_b_n @ a.C_b_n.T))
    assert bound.max() > 0.1 * ARCSEC  # a slide turns the DR's frame by arcseconds
    np.testing.assert_allclose(turn, bound, rtol=1e-3, atol=1e-4 * ARCSEC)


def test_aligner_grows_phi_d_variance_by_the_coherent_sum_of_the_bounds() -> None:
    """The variance the aligner adds to phi_D is the square of the running sum of the
    bounds (a coherent error), not their sum of squares; nothing else in P moves."""
    al = Aligner(AlignerConfig(), NavState(0.0, np.eye(3), np.zeros(3), LAT0, LON0, H0))
    al.navigator.dr._f.v[:] = (8.0, -3.0, 0.0)  # the DR moving while the SINS is at rest
    al.P[:] = 0.0  # so that P is what was added, free of the prior's rounding
    for _ in range(5):
        add_dr_turn(al.P, al.navigator.dr_turn_bound(0.1), al._dr_turn_sum)  # as _predict
    d = transport_turn_bound(np.array([-8.0, 3.0, 0.0]), LAT0, H0, 0.1)
    added = al.P.copy()
    np.testing.assert_allclose(np.diag(added)[PHI_D], (5 * d) ** 2, rtol=1e-9)
    added[PHI_D, PHI_D] -= np.diag(np.diag(added)[PHI_D])
    assert not added.any()
