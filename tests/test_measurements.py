"""Every H against central finite differences of its nonlinear measurement function.

Errors are injected in the filter's convention (attitude on the rotation, not on Euler
angles): ``C_computed = exp(-[phi x]) C_true``, ``alpha_hat = alpha_true - alpha``,
``speed_used = (1 + dK) speed``.
"""

from __future__ import annotations

import numpy as np
import pytest

from align import error_model as em
from align import measurements as ms
from align.dead_reckoning import imu_velocity_m_from_speed
from align.rotations import C_b_n_from_euler, rotation_matrix_from_rotvec

R_IMU = np.array([0.1, 1.35, 0.3])
R_SENSOR = np.array([0.0, 2.5, 0.2])
ALPHA_TRUE = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)

# (pitch, roll, yaw, speed, omega_nb_b)
POINTS = {
    "straight": (0.0, 0.0, 0.4, 15.0, np.zeros(3)),
    "turning": (0.01, -0.02, 2.0, 12.0, np.array([0.0, 0.0, 0.1])),
    "climbing": (0.08, 0.03, -1.0, 10.0, np.array([0.01, 0.0, -0.02])),
    "stationary": (0.0, 0.01, 0.0, 0.0, np.zeros(3)),
}
# first-order truncation after the central difference is O(dx^3); with the sizes below
# the residual is < 1e-9 relative, so agreement to 1e-6 of the largest term is a real check
RTOL = 1e-6
ABS_FLOOR = 1e-12  # rounding of velocities of ~15 m/s and angles of ~1 rad


def _dx(rng: np.random.Generator) -> np.ndarray:
    dx = np.zeros(em.N_STATES)
    dx[em.PHI] = rng.normal(size=3) * 1e-4
    dx[em.DV] = rng.normal(size=3) * 1e-2
    dx[em.DPOS] = [1e-7, -1e-7, 0.5]
    dx[em.PHI_D] = rng.normal(size=3) * 1e-4
    dx[em.ALPHA] = rng.normal(size=3) * 1e-4
    dx[em.I_DK] = 1e-4
    return dx


def _truth(point):
    pitch, roll, yaw, speed, omega_b = point
    C = C_b_n_from_euler(pitch, roll, yaw)
    C_b_m = rotation_matrix_from_rotvec(ALPHA_TRUE)
    v_m = imu_velocity_m_from_speed(speed, C_b_m @ omega_b, R_SENSOR, R_IMU)
    return C, C @ C_b_m.T @ v_m, speed, omega_b


def _computed(point, dx):
    C, v_n, speed, omega_b = _truth(point)
    C_s = rotation_matrix_from_rotvec(-dx[em.PHI]) @ C
    C_d = rotation_matrix_from_rotvec(-dx[em.PHI_D]) @ C
    C_b_m_hat = rotation_matrix_from_rotvec(ALPHA_TRUE - dx[em.ALPHA])
    speed_c = (1.0 + dx[em.I_DK]) * speed
    v_imu_m = imu_velocity_m_from_speed(speed_c, C_b_m_hat @ omega_b, R_SENSOR, R_IMU)
    return C_s, v_n + dx[em.DV], C_d, C_b_m_hat, speed_c, v_imu_m, omega_b


def _z(name: str, point, dx) -> np.ndarray:
    C_s, v_s, C_d, C_b_m_hat, _, v_imu_m, omega_b = _computed(point, dx)
    if name == "attitude":
        return ms.attitude_difference(C_s, C_d)
    if name == "velocity":
        return ms.velocity_difference(v_s, ms.dr_velocity_n(C_d, C_b_m_hat.T, v_imu_m))
    if name == "nhc":
        return ms.nhc_velocity(C_s, v_s, C_b_m_hat, omega_b, R_IMU)
    raise ValueError(name)


def _measurement(name: str, point) -> ms.Measurement:
    C_s, v_s, C_d, C_b_m_hat, speed, v_imu_m, omega_b = _computed(point, np.zeros(em.N_STATES))
    if name == "attitude":
        return ms.attitude_measurement(C_s, C_d, 1e-5)
    if name == "velocity":
        lever = em.lever_arm_alpha_partial(C_b_m_hat @ omega_b, R_SENSOR, R_IMU)
        return ms.velocity_measurement(v_s, C_d, v_imu_m, speed, C_b_m_hat.T, 0.1, lever)
    if name == "nhc":
        return ms.nhc_measurement(C_s, v_s, C_b_m_hat, omega_b, R_IMU, 0.1)
    raise ValueError(name)


@pytest.mark.parametrize("point_name", list(POINTS))
@pytest.mark.parametrize("name", ["attitude", "velocity", "nhc"])
def test_H_against_finite_differences(name: str, point_name: str) -> None:
    point = POINTS[point_name]
    rng = np.random.default_rng(7)
    m = _measurement(name, point)
    z0 = _z(name, point, np.zeros(em.N_STATES))
    np.testing.assert_allclose(m.z, z0, atol=1e-12)
    for _ in range(3):
        dx = _dx(rng)
        dz = 0.5 * (_z(name, point, dx) - _z(name, point, -dx))
        lin = m.H @ dx
        # alpha is fed back additively (alpha_hat += x_alpha) while H treats it as a
        # rotation composed with C_b_m: the two differ by a rotation of at most
        # |alpha_true| |alpha| / 2 (BCH), which turns a velocity of |v|
        speed = np.linalg.norm(_truth(point)[1])
        bch = 0.5 * np.linalg.norm(ALPHA_TRUE) * np.linalg.norm(dx[em.ALPHA]) * speed
        tol = RTOL * np.max(np.abs(lin)) + bch + ABS_FLOOR
        assert np.all(np.abs(dz - lin) <= tol), f"{name} at {point_name}: {dz} vs {lin}"


def test_attitude_difference_is_phi_minus_phi_D() -> None:
    C = C_b_n_from_euler(0.1, 0.2, 0.3)
    phi = np.radians([1.0, -0.5, 1.0])  # the coarse-alignment size
    phi_d = phi + np.array([1e-4, -2e-4, 5e-5])
    z = ms.attitude_difference(
        rotation_matrix_from_rotvec(-phi) @ C, rotation_matrix_from_rotvec(-phi_d) @ C
    )
    # first order in phi_D - phi only up to the product (phi x dphi)/2 ~ 4e-6 rad
    np.testing.assert_allclose(z, phi - phi_d, atol=5e-6)


def test_nhc_zero_on_truth_and_builders_reject_nonfinite() -> None:
    point = POINTS["turning"]
    C, v_n, _, omega_b = _truth(point)
    C_b_m = rotation_matrix_from_rotvec(ALPHA_TRUE)
    # the truth satisfies the constraint at the rear axle (lever arm included)
    np.testing.assert_allclose(ms.nhc_velocity(C, v_n, C_b_m, omega_b, R_IMU), 0.0, atol=1e-12)
    # without the lever arm a 0.1 rad/s turn reads 0.135 m/s lateral
    assert abs(ms.nhc_velocity(C, v_n, C_b_m, omega_b, np.zeros(3))[0]) > 0.1
    assert ms.nhc_measurement(C, v_n * np.nan, C_b_m, omega_b, R_IMU, 0.1) is None
    assert ms.baro_measurement(400.0, float("inf"), 1.0) is None
    b = ms.baro_measurement(401.0, 400.0, 1.0)
    assert b is not None and b.z[0] == pytest.approx(1.0) and b.H[0, 8] == 1.0


def test_compiled_rows_match_the_interpreted_code() -> None:
    """fill_velocity / fill_nhc compiled against the same source run by Python."""
    from align import _kernels

    if not _kernels.ENABLED:
        pytest.skip("numba switched off: only the interpreted code exists")
    C_s, v_s, C_d, C_b_m_hat, speed, v_imu_m, omega_b = _computed(
        POINTS["climbing"], _dx(np.random.default_rng(3)))
    lever = em.lever_arm_alpha_partial(C_b_m_hat @ omega_b, R_SENSOR, R_IMU)
    C_m_b = np.ascontiguousarray(C_b_m_hat.T)
    for fill, args, m in (
        (ms.fill_velocity, (v_s, C_d, v_imu_m, speed, C_m_b, lever), 3),
        (ms.fill_nhc, (C_s, v_s, C_b_m_hat, omega_b, R_IMU), 2),
    ):
        zc, Hc, zp, Hp = np.zeros(m), np.zeros((m, 25)), np.zeros(m), np.zeros((m, 25))
        assert fill(zc, Hc, *args) and fill.py_func(zp, Hp, *args)
        # same operations in the same order: 1e-9 relative is the contract
        np.testing.assert_allclose(zc, zp, rtol=1e-9, atol=0.0)
        np.testing.assert_allclose(Hc, Hp, rtol=1e-9, atol=0.0)
        assert np.count_nonzero(Hp) >= 3 * m


def test_velocity_noise_along_track_only_where_the_sensor_measures() -> None:
    # R: the aiding noise along the vehicle axis, the constraint's across it; the explicit
    # constraint being on leaves only the along-track row (no information counted twice)
    rng = np.random.default_rng(3)
    m = ms.Measurement("velocity", rng.normal(size=3), rng.normal(size=(3, 25)), np.eye(3))
    C_m_n = rotation_matrix_from_rotvec(np.array([0.02, -0.01, 0.6]))
    right, fwd, up = C_m_n.T
    full = ms.velocity_noise_along_track(m, C_m_n, 0.1, 0.02, 0.05, along_track_only=False)
    assert fwd @ full.R @ fwd == pytest.approx(0.1**2)
    assert right @ full.R @ right == pytest.approx(0.02**2)
    assert up @ full.R @ up == pytest.approx(0.05**2)
    assert right @ full.R @ fwd == pytest.approx(0.0, abs=1e-15)
    one = ms.velocity_noise_along_track(m, C_m_n, 0.1, 0.02, 0.05, along_track_only=True)
    assert one.z.shape == (1,) and one.H.shape == (1, 25)
    assert one.z[0] == pytest.approx(fwd @ m.z)
    np.testing.assert_allclose(one.H[0], fwd @ m.H)
    assert one.R[0, 0] == pytest.approx(0.1**2)


def test_constraint_sigma_grows_with_lateral_acceleration() -> None:
    lat0, vert = ms.constraint_sigmas(0.0, 0.0, 15.0, 0.02, 0.05, 0.004, 0.0025)
    assert (lat0, vert) == (pytest.approx(0.02), pytest.approx(0.05))
    # a 0.3 g turn at 12.1 m/s (omega 0.243 rad/s): rear slip ~0.6 deg -> ~0.14 m/s sideways
    lat, _ = ms.constraint_sigmas(0.243, 0.0, 12.1, 0.02, 0.05, 0.004, 0.0025)
    assert 0.12 < lat < 0.16
    assert ms.constraint_sigmas(-0.243, 0.0, 12.1, 0.02, 0.05, 0.004, 0.0025)[0] == \
        pytest.approx(lat)


def test_constraint_sigma_vertical_grows_with_longitudinal_acceleration() -> None:
    # braking at 0.5 g from 20 m/s: the body dives ~0.7 deg -> ~0.25 m/s out of plane
    _, vert = ms.constraint_sigmas(0.0, -4.9, 20.0, 0.02, 0.05, 0.0025, 0.0025)
    assert 0.2 < vert < 0.3
    assert ms.constraint_sigmas(0.0, 4.9, 20.0, 0.02, 0.05, 0.0025, 0.0025)[1] == \
        pytest.approx(vert)
