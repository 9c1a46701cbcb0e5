"""Consistency of truth and virtual IMU (DESIGN.md section 3): error-free increments from
analytic motions, fed to the project's SINS (align.strapdown) and to an independent ECEF
mechanization written here, reproduce the IMU-point truth.

Tolerances (the brief's, far below what the filter estimates): attitude 10 arcsec,
velocity 0.02 m/s, position 1 m. The 600 s run uses physics 200 Hz / IMU 100 Hz to keep
the test fast; larger steps make the discretisation residuals larger, not smaller.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from align import earth
from align.rotations import rotation_matrix_from_rotvec, rotvec_from_rotation_matrix, skew
from align.strapdown import NavState, Strapdown
from vehiclesim.scenario import parse_scenario
from vehiclesim.sensors import SensorSuite
from vehiclesim.truth import analytic as ft
from vehiclesim.truth.builder import TruthBuilder

ATT_TOL_ARCSEC = 10.0  # brief: a few arcsec, far below the arcminute-level alignment errors
VEL_TOL = 0.02  # m/s, brief
POS_TOL = 1.0  # m over 600 s, brief
ARCSEC = math.pi / (180 * 3600)


def _scenario(physics_hz: int = 400, imu_hz: int = 200):
    return parse_scenario(
        {
            "name": "roundtrip",
            "duration_s": 600,
            "route": {"segments": [{"length_m": 100}]},
            "speed_profile": [{"t_s": 0, "speed_mps": 0}],
            "physics": {"rate_hz": physics_hz},
            "sensors": {
                "imu": {"rate_hz": imu_hz},
                "radar": {"rate_hz": 50},
                "odometer": {"rate_hz": 50},
                "baro": {"rate_hz": 10},
            },
        }
    )


def _imu_and_truth(motion, duration_s, physics_hz=400, imu_hz=200):
    """Ideal IMU samples and the IMU-point truth at each sample time (plus t = 0)."""
    sc = _scenario(physics_hz, imu_hz)
    tb = TruthBuilder(sc)
    imu = SensorSuite(sc, 0, ideal=True).imu
    samples, truth = [], []
    for k, s in enumerate(motion.states(duration_s, physics_hz)):
        row = tb.step(s)
        m = imu.step(row)
        if k == 0 or m is not None:
            truth.append(row)
        if m is not None:
            samples.append(m)
    return samples, truth


def _errors(C_true, v_true, lat_t, lon_t, h_t, C, v, lat, lon, h):
    att = np.abs(rotvec_from_rotation_matrix(C_true @ C.T)).max() / ARCSEC
    RM, RN = earth.radii(lat_t)
    dpos = np.array(
        [(lon - lon_t) * (RN + h_t) * math.cos(lat_t), (lat - lat_t) * (RM + h_t), h - h_t]
    )
    return att, float(np.abs(v - v_true).max()), float(np.abs(dpos).max())


def _run_project_sins(samples, truth, every=50):
    r0 = truth[0]
    sd = Strapdown(NavState(r0.t, r0.C_b_n, r0.imu_v_n, r0.imu_lat, r0.imu_lon, r0.imu_h))
    worst = np.zeros(3)
    for j, m in enumerate(samples, start=1):
        sd.step(m)
        if j % every == 0 or j == len(samples):
            s, r = sd.state, truth[j]
            e = _errors(
                r.C_b_n, r.imu_v_n, r.imu_lat, r.imu_lon, r.imu_h, s.C_b_n, s.v_n, s.lat, s.lon, s.h
            )
            worst = np.maximum(worst, e)
    return worst


def _geodetic_from_ecef(r: np.ndarray) -> tuple[float, float, float]:
    """Iterative inverse of earth.ecef_from_geodetic (converges to 1e-12 rad in 5 steps)."""
    x, y, z = r
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1 - earth.E2))
    h = 0.0
    for _ in range(6):
        _, RN = earth.radii(lat)
        h = p / math.cos(lat) - RN
        lat = math.atan2(z, p * (1 - earth.E2 * RN / (RN + h)))
    return lat, lon, h


def _run_ecef_mechanization(samples, truth, every=50):
    """Independent check: mechanization in ECEF (no local-level frame, no transport
    rate): attitude C_b_e turned by the increments (first order coning term) and by the
    Earth's rotation; velocity over the Earth with the mid-interval attitude, Coriolis
    -2 omega_ie x v and the normal gravity vector along the ellipsoid normal."""
    r0 = truth[0]
    Cne = earth.C_n_e(r0.imu_lat, r0.imu_lon)
    C = Cne @ r0.C_b_n
    v = Cne @ r0.imu_v_n
    r = earth.ecef_from_geodetic(r0.imu_lat, r0.imu_lon, r0.imu_h)
    w_ie = np.array([0.0, 0.0, earth.OMEGA_IE])
    dth_prev = np.zeros(3)
    t = r0.t
    worst = np.zeros(3)
    for j, m in enumerate(samples, start=1):
        dt = m.t - t
        t = m.t
        phi = m.dtheta_b + np.cross(dth_prev, m.dtheta_b) / 12.0
        dth_prev = m.dtheta_b
        E = rotation_matrix_from_rotvec(-w_ie * dt)
        E_half = rotation_matrix_from_rotvec(-w_ie * dt / 2)
        C_mid = E_half @ C @ rotation_matrix_from_rotvec(phi / 2)
        C = E @ C @ rotation_matrix_from_rotvec(phi)
        # mid-interval position and velocity, predicted with the start values
        r_mid = r + 0.5 * dt * v
        lat, lon, h = _geodetic_from_ecef(r_mid)
        g_e = earth.C_n_e(lat, lon) @ earth.gravity_n(lat, h)
        dv_sf = C_mid @ m.dv_b
        v_mid = v + 0.5 * (dv_sf + (g_e - 2 * np.cross(w_ie, v)) * dt)
        v_new = v + dv_sf + (g_e - 2 * skew(w_ie) @ v_mid) * dt
        r = r + 0.5 * dt * (v + v_new)
        v = v_new
        if j % every == 0 or j == len(samples):
            tr = truth[j]
            lat, lon, h = _geodetic_from_ecef(r)
            Cen = earth.C_n_e(lat, lon).T
            e = _errors(
                tr.C_b_n,
                tr.imu_v_n,
                tr.imu_lat,
                tr.imu_lon,
                tr.imu_h,
                Cen @ C,
                Cen @ v,
                lat,
                lon,
                h,
            )
            worst = np.maximum(worst, e)
    return worst


def _check(worst, label):
    att, vel, pos = worst
    assert att < ATT_TOL_ARCSEC, f"{label}: attitude error {att:.3g} arcsec"
    assert vel < VEL_TOL, f"{label}: velocity error {vel:.3g} m/s"
    assert pos < POS_TOL, f"{label}: position error {pos:.3g} m"


@pytest.fixture(scope="module")
def long_run():
    """600 s of weaving, pitching, rolling, accelerating motion around a slow turn."""
    return _imu_and_truth(ft.sinusoidal(), 600.0, physics_hz=200, imu_hz=100)


@pytest.mark.slow
def test_project_sins_reproduces_600s_sinusoidal_turning_truth(long_run):
    samples, truth = long_run
    assert len(samples) == 60000
    _check(_run_project_sins(samples, truth), "align.strapdown, 600 s")


@pytest.mark.slow
def test_independent_ecef_mechanization_agrees(long_run):
    """First 100 s of the long run (numpy per sample is slow; 200 s measured by hand)."""
    samples, truth = long_run
    _check(_run_ecef_mechanization(samples[:10000], truth, every=500), "ECEF, 100 s")


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,motion",
    [
        ("circle", ft.circle(speed_mps=15.0, yaw_rate_deg_s=10.0)),
        ("slope", ft.slope(grade_percent=8.0, speed_mps=5.0, accel_mps2=0.3)),
        ("stationary", ft.stationary(yaw_deg=40.0, pitch_deg=3.0, roll_deg=-2.0)),
    ],
)
def test_project_sins_reproduces_default_rates(name, motion):
    samples, truth = _imu_and_truth(motion, 40.0)
    _check(_run_project_sins(samples, truth), f"align.strapdown, {name}")


def test_roundtrip_is_sensitive_to_a_missing_earth_term():
    """The check can fail: drop the transport-rate part of the gyros (a classic
    inverse-strapdown bug) and the 9 km-scale attitude error appears."""
    samples, truth = _imu_and_truth(ft.straight(speed_mps=30.0, yaw_deg=90.0), 20.0)
    bad = []
    for m, r in zip(samples, truth[1:], strict=True):
        w_en = earth.omega_en_n(r.imu_lat, r.imu_h, r.imu_v_n)
        bad.append(type(m)(m.t, m.dtheta_b - r.C_b_n.T @ w_en / 200.0, m.dv_b))
    att, _, _ = _run_project_sins(bad, truth)
    # 30 m/s west over 20 s turns the local vertical by 600 m / 6.4e6 m = 19 arcsec
    assert att > ATT_TOL_ARCSEC
