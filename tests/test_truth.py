"""Truth builder: geodetic integration, IMU-point truth, installation convention,
side slip and airborne flags, TruthLog storage and streaming."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from align import earth
from align.rotations import rotation_matrix_from_quat
from vehiclesim.scenario import parse_scenario
from vehiclesim.truth import analytic as ft
from vehiclesim.truth.builder import ARCMIN, TruthBuilder
from vehiclesim.truth.truth_log import TruthLog


def _scenario(**imu):
    return parse_scenario(
        {
            "name": "truth",
            "duration_s": 60,
            "route": {"segments": [{"length_m": 100}]},
            "speed_profile": [{"t_s": 0, "speed_mps": 0}],
            "sensors": {"imu": imu},
        }
    )


def _rows(motion, duration_s, sc=None, log=None):
    tb = TruthBuilder(sc or _scenario(), log)
    return [tb.step(s) for s in motion.states(duration_s, 400)]


@pytest.mark.slow
def test_geodetic_integration_matches_an_ode_solver():
    """North-east climb at 20 m/s for 60 s against solve_ivp on the curvilinear equations."""
    motion = ft.VehicleMotion(
        yaw=ft.Profile(-0.7), pitch=ft.Profile(0.05), forward=ft.Profile(20.0, 0.1)
    )
    rows = _rows(motion, 60.0)
    sc = _scenario()
    o = sc.origin

    def rhs(t, y):
        return earth.geodetic_rates(y[0], y[2], motion.state(t).v_w)

    sol = solve_ivp(
        rhs,
        (0, 60),
        [math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m],
        rtol=1e-12,
        atol=1e-14,
    )
    lat, lon, h = sol.y[:, -1]
    r = rows[-1]
    RM, RN = earth.radii(lat)
    # trapezoid on a smooth velocity at 400 Hz: error ~ dt^2 * accel * T ~ 1e-5 m
    assert (r.lat - lat) * RM == pytest.approx(0.0, abs=1e-3)
    assert (r.lon - lon) * RN * math.cos(lat) == pytest.approx(0.0, abs=1e-3)
    assert r.h == pytest.approx(h, abs=1e-3)


def test_imu_point_is_offset_by_the_lever_arm_and_moves_with_omega_cross_r():
    sc = _scenario(lever_arm_m=(0.4, 1.35, 0.3))
    rows = _rows(ft.circle(speed_mps=10.0, yaw_rate_deg_s=6.0, yaw_deg=20.0), 10.0, sc)
    r_m = np.array([0.4, 1.35, 0.3])
    for r in (rows[0], rows[-1]):
        d_n = r.C_m_n @ r_m
        RM, RN = earth.radii(r.lat)
        got = np.array(
            [
                (r.imu_lon - r.lon) * (RN + r.h) * math.cos(r.lat),
                (r.imu_lat - r.lat) * (RM + r.h),
                r.imu_h - r.h,
            ]
        )
        # each point is integrated on its own (velocity linear between steps), so the
        # rigid offset holds to the trapezoid's O(dt^2 |a|) ~ 1e-6 m; 0.1 mm is ample
        np.testing.assert_allclose(got, d_n, atol=1e-4)
        np.testing.assert_allclose(
            r.imu_v_n, r.v_n + r.C_m_n @ np.cross(r.omega_wm_m, r_m), atol=1e-12
        )


def test_installation_convention_nhc_components_in_b():
    """C_b_m = rotvec(alpha): moving along y_m at V, the IMU sees +alpha_z V laterally and
    -alpha_x V vertically (the opposite sign of DESIGN.md section 5, see truth.py)."""
    alpha_arcmin = (3.0, 10.0, 5.0)
    sc = _scenario(installation_arcmin=alpha_arcmin, lever_arm_m=(0.0, 0.0, 0.0))
    V = 15.0
    r = _rows(ft.straight(speed_mps=V, yaw_deg=33.0), 0.1, sc)[-1]
    v_b = r.C_b_n.T @ r.imu_v_n
    ax, _, az = np.array(alpha_arcmin) * ARCMIN
    # first order in alpha: second-order terms ~ alpha^2 V = 1e-5 m/s
    assert v_b[0] == pytest.approx(+az * V, abs=1e-4)
    assert v_b[2] == pytest.approx(-ax * V, abs=1e-4)


@pytest.mark.parametrize(
    "motion,expected_deg",
    [
        (ft.circle(speed_mps=10.0, yaw_rate_deg_s=10.0), 0.0),  # rolling: no side slip
        (ft.lateral_drift(speed_mps=2.0, yaw_deg=50.0), -90.0),  # sliding to the right
        (
            ft.VehicleMotion(
                yaw=ft.Profile(1.0), forward=ft.Profile(10.0), lateral=ft.Profile(-1.0)
            ),
            math.degrees(math.atan(0.1)),
        ),  # left
        (ft.VehicleMotion(forward=ft.Profile(-5.0)), -180.0),  # reversing
    ],
)
def test_side_slip_angle(motion, expected_deg):
    r = _rows(motion, 0.05)[-1]
    assert r.side_slip_deg == pytest.approx(expected_deg, abs=1e-9)


def test_airborne_flag():
    motion = ft.VehicleMotion(forward=ft.Profile(10.0), airborne=lambda t: 0.02 < t < 0.04)
    rows = _rows(motion, 0.06)
    # rows every 10 ms: only t = 0.03 s lies strictly inside (0.02, 0.04)
    assert [r.airborne for r in rows[::4]] == [False, False, False, True, False, False, False]


def test_truth_log_grows_saves_and_loads_bit_exact(tmp_path):
    log = TruthLog(chunk_rows=100)
    rows = _rows(ft.sinusoidal(), 1.0, log=log)
    assert len(log) == len(rows) == 401
    r = rows[200]
    assert log["t"][200] == r.t and log["imu_lat"][200] == r.imu_lat
    q = np.array([log[c][200] for c in ("imu_q_w", "imu_q_x", "imu_q_y", "imu_q_z")])
    np.testing.assert_allclose(rotation_matrix_from_quat(q), r.C_b_n, atol=1e-15)
    path = tmp_path / "truth.csv"
    log.save_csv(path)
    back = TruthLog.load(path)
    assert back.columns == log.columns
    assert np.array_equal(back.data, log.data)


def test_truth_npz_loads_bit_exact_and_names_a_broken_column(tmp_path):
    """truth_physics.npz as a run writes it, read back by the two inflating threads: every
    column in its place; a column of the wrong length or a file without 't' is named."""
    from align.logs import LogFormatError
    from vehiclesim.truth.truth_log import truth_log_from_npz

    log = TruthLog(chunk_rows=100)
    _rows(ft.sinusoidal(), 1.0, log=log)
    good = tmp_path / "good.npz"
    np.savez_compressed(good, **log.as_dict(), chassis=np.array("analytic"))
    back = truth_log_from_npz(good)
    assert back.columns == log.columns and np.array_equal(back.data, log.data)
    assert all(np.array_equal(back[c], log[c]) for c in log.columns)
    short = tmp_path / "short.npz"
    np.savez_compressed(short, **{**log.as_dict(), "omega_z": log["omega_z"][:-1]})
    with pytest.raises(LogFormatError, match="'omega_z' has shape \\(400,\\), expected \\(401,\\)"):
        truth_log_from_npz(short)
    no_t = tmp_path / "no_t.npz"
    np.savez_compressed(no_t, **{c: log[c] for c in log.columns if c != "t"})
    with pytest.raises(LogFormatError, match="no 't' column"):
        truth_log_from_npz(no_t)


def test_truth_log_streams_so_a_killed_run_keeps_its_rows(tmp_path):
    path = tmp_path / "stream.csv"
    log = TruthLog(stream_to=path)
    log._stream._interval = 0.0  # flush on every row, as if a second had passed
    _rows(ft.straight(), 0.1, log=log)
    # not closed (a killed process): the file already holds every row
    back = TruthLog.load(path)
    assert len(back) == 41 and np.array_equal(back.data, log.data)
    log.close()


def test_a_row_without_its_stored_values_gives_the_same_log_values():
    """A row read from an old truth file carries no ``values``: the table's and the sensor
    log's values are then computed from its fields, bit for bit those stored."""
    import dataclasses

    from vehiclesim.truth.truth_row import sensor_log_truth_values, truth_row_values

    motion = ft.VehicleMotion(yaw=ft.Profile(0.3, 0.1), forward=ft.Profile(10.0))
    sc = _scenario(installation_arcmin=(3.0, 0.0, -2.0), lever_arm_m=(0.2, 1.0, 0.5))
    for row in _rows(motion, 0.02, sc):
        bare = dataclasses.replace(row, values=None)
        np.testing.assert_array_equal(np.asarray(truth_row_values(bare)), row.values)
        np.testing.assert_array_equal(sensor_log_truth_values(bare), sensor_log_truth_values(row))
