"""Property-based tests (hypothesis) of the maths and the log reader.

Each property holds for every input the strategy can draw; hypothesis shrinks a failing
case to the simplest one. Draws are seeded by the test database, so a failure repeats.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from align import rotations as R
from align.earth import ecef_from_geodetic, radii
from align.kalman import joseph_update
from align.logs import LogFormatError, read_sensor_log
from vehiclesim.truth.geodesy import local_xy

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
# rotation vectors up to just below pi: the log map is unique there
rotvec = (
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.0, math.pi - 1e-6))
    .filter(lambda v: math.hypot(v[0], v[1], v[2]) > 1e-3)
    .map(lambda v: np.array(v[:3]) / math.hypot(v[0], v[1], v[2]) * v[3])
)


# first calls compile numba kernels: no per-example deadline
DEADLINE = settings(deadline=None)


@DEADLINE
@given(rotvec)
def test_rotation_vector_matrix_quaternion_round_trips(rv: np.ndarray) -> None:
    C = R.rotation_matrix_from_rotvec(rv)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(C) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R.rotvec_from_rotation_matrix(C), rv, atol=1e-8)
    q = R.quat_from_rotation_matrix(C)
    np.testing.assert_allclose(R.rotation_matrix_from_quat(q), C, atol=1e-12)
    np.testing.assert_allclose(R.rotvec_from_quat(R.quat_from_rotvec(rv)), rv, atol=1e-9)


@DEADLINE
@given(rotvec, rotvec)
def test_quaternion_product_is_the_matrix_product(a: np.ndarray, b: np.ndarray) -> None:
    qa, qb = R.quat_from_rotvec(a), R.quat_from_rotvec(b)
    np.testing.assert_allclose(
        R.rotation_matrix_from_quat(R.quat_multiply(qa, qb)),
        R.rotation_matrix_from_quat(qa) @ R.rotation_matrix_from_quat(qb),
        atol=1e-12,
    )


@DEADLINE
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), angle)
def test_euler_angles_round_trip(pitch: float, roll: float, yaw: float) -> None:
    # pitch within +-86 deg: the sequence Rz Rx Ry is singular at pitch = +-90 deg
    C = R.C_b_n_from_euler(pitch, roll, yaw)
    np.testing.assert_allclose(R.C_b_n_from_euler(*R.euler_from_C_b_n(C)), C, atol=1e-10)


@DEADLINE
@given(st.floats(-1.5, 1.5), angle, st.floats(-500.0, 9000.0))
def test_geodetic_ecef_inverts(lat: float, lon: float, h: float) -> None:
    x = ecef_from_geodetic(lat, lon, h)
    lat2, lon2, h2 = pymap3d.ecef2geodetic(*x, deg=False)
    assert lat2 == pytest.approx(lat, abs=1e-11)  # 1e-11 rad = 0.06 mm
    assert math.remainder(lon2 - lon, 2 * math.pi) == pytest.approx(0.0, abs=1e-11)
    assert h2 == pytest.approx(h, abs=1e-4)


@DEADLINE
@given(
    st.floats(-1.3, 1.3),
    st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3), st.floats(-100, 100)),
)
def test_local_xy_inverts_a_small_offset(lat0: float, d: tuple[float, float, float]) -> None:
    origin = (lat0, 0.3, 200.0)
    R_M, R_N = radii(lat0)
    lat = lat0 + d[1] / (R_M + origin[2])
    lon = origin[1] + d[0] / ((R_N + origin[2]) * math.cos(lat0))
    np.testing.assert_allclose(local_xy(lat, lon, origin[2] + d[2], origin), d, atol=1e-6)


@st.composite
def kalman_problem(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    n = draw(st.integers(2, 8))
    m = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    A = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-4, 2, size=n)
    P = A @ A.T + np.eye(n) * 10.0 ** draw(st.floats(-12, -2))
    H = rng.normal(size=(m, n)) * (rng.uniform(size=(m, n)) < 0.7)
    R_ = np.diag(10.0 ** rng.uniform(-4, 1, size=m))
    z = rng.normal(size=m)
    return np.zeros(n), P, z, H, R_


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kalman_problem())
def test_covariance_update_stays_symmetric_and_positive_definite(
    problem: tuple[np.ndarray, ...],
) -> None:
    x, P, z, H, R_ = problem
    n = P.shape[0]
    x1, P1, nis, status = joseph_update(x.copy(), P.copy(), z, H, R_, None, np.zeros((4, n, n)))
    assert status == 0 and nis >= 0.0
    np.testing.assert_allclose(P1, P1.T, atol=1e-12 * np.abs(P).max())
    eig = np.linalg.eigvalsh(0.5 * (P1 + P1.T))
    assert eig.min() > -1e-9 * eig.max()
    # information only: no variance grows
    assert np.all(np.diag(P1) <= np.diag(P) * (1 + 1e-9) + 1e-15)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.sampled_from(["imu.csv", "radar.csv", "log.json", "truth.csv", "baro.csv"]),
    st.binary(max_size=400),
)
def test_log_reader_never_crashes_on_arbitrary_bytes(
    tmp_path: Path, name: str, data: bytes
) -> None:
    log = tmp_path / "log"
    log.mkdir(exist_ok=True)
    (log / "imu.csv").write_text(
        "t,dtheta_x,dtheta_y,dtheta_z,dv_x,dv_y,dv_z\n"
        "0.005,0,0,0,0,0,0.049\n0.010,0,0,0,0,0,0.049\n"
    )
    for other in ("radar.csv", "log.json", "truth.csv", "baro.csv"):
        (log / other).unlink(missing_ok=True)
    (log / name).write_bytes(data)
    try:
        read_sensor_log(log)
    except LogFormatError as err:
        assert str(err)  # a message, never an empty one
