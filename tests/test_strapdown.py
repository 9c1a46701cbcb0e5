"""SINS mechanization: stationary, closed-form motion, coning, feedback convention."""

from __future__ import annotations

import numpy as np
import pytest

from align import earth
from align import rotations as R
from align.messages import ImuSample
from align.strapdown import NavState, Strapdown, attitude_update, sins_update

ARCSEC = np.radians(1.0 / 3600.0)


def attitude_error(C_comp: np.ndarray, C_true: np.ndarray) -> np.ndarray:
    """phi (3,) rad with C_comp = exp(-[phi x]) C_true."""
    return R.rotvec_from_rotation_matrix(C_true @ C_comp.T)


def run_constant(state: NavState, w_b: np.ndarray, f_b: np.ndarray, dt: float, n: int):
    nav = Strapdown(state)
    a, u = w_b * dt, f_b * dt
    for k in range(1, n + 1):
        nav.propagate(state.t + k * dt, a, u)
    return nav.state


@pytest.mark.slow
def test_stationary_one_hour() -> None:
    lat, lon, h = np.radians(52.3), np.radians(4.9), 35.0
    C = R.C_b_n_from_euler(0.02, -0.01, 2.0)
    # exact increments at rest: body fixed to n, which turns with the Earth
    w_b = C.T @ earth.omega_ie_n(lat)
    f_b = C.T @ np.array([0.0, 0.0, earth.gravity(lat, h)])
    dt, T = 0.01, 3600.0
    s = run_constant(NavState(0.0, C, np.zeros(3), lat, lon, h), w_b, f_b, dt, int(T / dt))
    assert s.t == pytest.approx(T)
    # rounding only: 1e-6 arcsec measured; 1e-3 arcsec leaves room for other platforms
    assert np.linalg.norm(attitude_error(s.C_b_n, C)) < 1e-3 * ARCSEC
    # a 1e-3 arcsec tilt would give Schuler-bounded ~ sqrt(g R) tilt = 4e-5 m/s, R tilt = 3 cm
    assert np.linalg.norm(s.v_n[:2]) < 1e-5
    assert abs(s.lat - lat) * earth.A < 1e-2 and abs(s.lon - lon) * earth.A < 1e-2
    # the vertical channel is unstable (time constant sqrt(R / 2g) = 570 s, x270 in 1 h):
    # 1 mm means any systematic vertical acceleration error is below ~1e-11 m/s^2
    assert abs(s.v_n[2]) < 1e-5 and abs(s.h - h) < 1e-3


def test_constant_velocity_east_along_a_parallel() -> None:
    # closed form: level, heading east, v_E constant, lat and h constant;
    # b is fixed in n, which turns at omega_in = omega_ie + omega_en (both constant)
    lat, lon, h, v_e = np.radians(30.0), 0.2, 120.0, 25.0
    v_n = np.array([v_e, 0.0, 0.0])
    C = R.C_b_n_from_euler(0.0, 0.0, -np.pi / 2)  # nose east
    w_in = earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v_n)
    w_b = C.T @ w_in
    f_n = np.cross(
        2 * earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v_n), v_n
    ) - earth.gravity_n(lat, h)
    f_b = C.T @ f_n
    dt, T = 0.005, 600.0
    s = run_constant(NavState(0.0, C, v_n, lat, lon, h), w_b, f_b, dt, int(T / dt))
    _, R_N = earth.radii(lat)
    lon_true = lon + v_e / ((R_N + h) * np.cos(lat)) * T
    # the mechanization must be exact to far below an arcsecond (DESIGN.md section 3)
    assert np.linalg.norm(attitude_error(s.C_b_n, C)) < 0.01 * ARCSEC
    np.testing.assert_allclose(s.v_n, v_n, atol=1e-5)  # m/s: 0.01 arcsec x g x 600 s
    assert abs(s.lat - lat) * earth.A < 1e-2  # m: centimetre over 15 km
    assert abs(s.lon - lon_true) * R_N * np.cos(lat) < 1e-2
    assert abs(s.h - h) < 1e-2


def coning_error(dt: float, two_sample: bool) -> float:
    """Attitude error after 10 s of coning (half-angle alpha, 2 Hz), no Earth rate."""
    alpha, Om = 0.05, 2.0 * np.pi * 2.0
    s, c = np.sin(alpha), np.cos(alpha)

    def C_true(t: float) -> np.ndarray:
        # q(t) = [cos(a/2), sin(a/2) (0, cos Om t, sin Om t)] (b to i)
        axis = np.array([0.0, np.cos(Om * t), np.sin(Om * t)])
        return R.rotation_matrix_from_rotvec(alpha * axis)

    def dtheta(t0: float, t1: float) -> np.ndarray:
        # exact integrals of omega_ib_b = [-Om (1 - cos a), -Om sin a sin Om t, Om sin a cos Om t]
        return np.array(
            [
                -Om * (1.0 - c) * (t1 - t0),
                s * (np.cos(Om * t1) - np.cos(Om * t0)),
                s * (np.sin(Om * t1) - np.sin(Om * t0)),
            ]
        )

    n = round(10.0 / dt)
    C = C_true(0.0)
    prev = np.zeros(3)
    zero = np.zeros(3)
    for k in range(n):
        a = dtheta(k * dt, (k + 1) * dt)
        C = attitude_update(C, a, prev if two_sample else zero, zero, dt)
        # the first interval has no predecessor: seed it with the exact previous one
        prev = a
        if k == 0 and two_sample:
            C = C_true(dt)
    return float(np.linalg.norm(attitude_error(C, C_true(n * dt))))


def test_coning_body_rates_are_consistent() -> None:
    # guard of the test itself: the rates above must generate the true attitude
    dt = 1e-4
    alpha, Om = 0.05, 2.0 * np.pi * 2.0
    t = 0.3
    C0 = R.rotation_matrix_from_rotvec(alpha * np.array([0.0, np.cos(Om * t), np.sin(Om * t)]))
    C1 = R.rotation_matrix_from_rotvec(
        alpha * np.array([0.0, np.cos(Om * (t + dt)), np.sin(Om * (t + dt))])
    )
    W = C0.T @ (C1 - C0) / dt
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    s, c = np.sin(alpha), np.cos(alpha)
    w_model = np.array(
        [-Om * (1 - c), -Om * s * np.sin(Om * (t + dt / 2)), Om * s * np.cos(Om * (t + dt / 2))]
    )
    np.testing.assert_allclose(w, w_model, atol=1e-5)  # rad/s: O(dt^2) forward difference


def test_two_sample_coning_correction_order() -> None:
    e1 = {dt: coning_error(dt, two_sample=False) for dt in (0.01, 0.005)}
    e2 = {dt: coning_error(dt, two_sample=True) for dt in (0.01, 0.005)}
    # one-sample: drift ~ (Om dt)^2 -> ratio 4 on halving dt; two-sample: (Om dt)^4 -> 16.
    # +-15 %: higher-order terms at Om dt = 0.06..0.13
    assert e1[0.01] / e1[0.005] == pytest.approx(4.0, rel=0.15)
    assert e2[0.01] / e2[0.005] == pytest.approx(16.0, rel=0.15)
    assert e2[0.005] < 1e-3 * e1[0.005]  # the correction removes three orders here


def test_shell_matches_pure_function_and_feedback_convention() -> None:
    rng = np.random.default_rng(7)
    s0 = NavState(
        0.0, R.C_b_n_from_euler(0.1, -0.05, 1.0), np.array([3.0, -4.0, 0.2]), 0.7, -1.2, 55.0
    )
    nav = Strapdown(s0)
    s = s0
    prev_a, prev_u = np.zeros(3), np.zeros(3)
    dt = 0.005
    for k in range(1, 201):
        a = rng.normal(scale=1e-3, size=3)
        u = rng.normal(scale=1e-2, size=3) + np.array([0.0, 0.0, 9.8 * dt])
        nav.step(ImuSample(k * dt, a, u))
        s = sins_update(s, a, u, prev_a, prev_u, dt)
        prev_a, prev_u = a, u
    # the shell re-orthonormalizes every 256 steps only: identical arithmetic here
    np.testing.assert_allclose(nav.state.C_b_n, s.C_b_n, atol=1e-15)
    np.testing.assert_allclose(nav.state.v_n, s.v_n, atol=1e-12)
    assert nav.state.lat == pytest.approx(s.lat, abs=1e-15)

    # feedback: errors are computed minus true
    phi, dv = np.array([1e-3, -2e-3, 3e-2]), np.array([0.1, -0.2, 0.05])
    before = nav.state
    nav.correct(phi, dv, 1e-6, -2e-6, 3.0)
    after = nav.state
    np.testing.assert_allclose(
        after.C_b_n, R.rotation_matrix_from_rotvec(phi) @ before.C_b_n, atol=1e-15
    )
    np.testing.assert_allclose(after.v_n, before.v_n - dv, atol=1e-15)
    assert after.lat == pytest.approx(before.lat - 1e-6, abs=1e-15)
    assert after.lon == pytest.approx(before.lon + 2e-6, abs=1e-15)
    assert after.h == pytest.approx(before.h - 3.0, abs=1e-12)
