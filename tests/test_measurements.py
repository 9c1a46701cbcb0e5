"""Every measurement model's H against central finite differences of its ``evaluate``.

Errors are injected on the navigators' values in the filter's convention, attitude on the
rotation (not on Euler angles): ``C_computed = (I - [phi x]) C_true`` (exactly
``exp(-[phi x])``), the same for the DR with phi_D and for the installation,
``C_b_m_hat = exp(-[alpha x]) C_b_m_true`` (alpha = true - estimate); velocity and
position additively; ``speed_used = (1 + dK) speed``; the gyro and accelerometer
residuals eps, nabla on the compensated rate and specific force. The linearisation
point is then built from those values by :func:`align.measurements.linearization_point`,
as the aligner builds it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import pytest

from align import array_measurements as am
from align import error_model as em
from align import measurements as ms
from align.aligner_config import AlignerConfig
from align.constraint import LATERAL_SHAPE_FACTOR, constraint_sigmas, tyre_slip_factor
from align.dead_reckoning import imu_velocity_m_from_speed
from align.earth import omega_en_n, omega_ie_n
from align.linearization import LinearizationPoint, linearization_point
from align.rotations import C_b_n_from_euler, rotation_matrix_from_rotvec
from align.units import G0

R_IMU = np.array([0.1, 1.35, 0.3])
R_SENSOR = np.array([0.0, 2.5, 0.2])
ALPHA_TRUE = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)
LAT, H0, G = math.radians(34.0), 400.0, 9.8


class Operating(NamedTuple):
    """The true motion: attitude (rad), sensor-point speed (m/s), body rate against the
    local level (b, rad/s), acceleration along the vehicle axis (m/s^2)."""

    pitch: float
    roll: float
    yaw: float
    speed: float
    omega_nb_b: np.ndarray
    accel: float
    slide: float = 0.0  # m/s, the rear axle's sideways velocity (x_m): the tyres slide


POINTS = {
    "stationary": Operating(0.0, 0.01, 0.0, 0.0, np.zeros(3), 0.0),
    "straight": Operating(0.0, 0.0, 0.4, 15.0, np.zeros(3), 1.0),
    "turning": Operating(0.01, -0.02, 2.0, 12.0, np.array([0.0, 0.0, 0.1]), -0.5),
    "climbing": Operating(0.08, 0.03, -1.0, 10.0, np.array([0.01, 0.0, -0.02]), 0.8),
    # a slide: the velocity leaves the vehicle axis by 14 deg, so the SINS-minus-DR velocity
    # is 3 m/s across it and the along-track row's direction matters to first order
    "sliding": Operating(0.0, 0.05, 1.0, 12.0, np.array([0.0, 0.0, 0.3]), -2.0, slide=3.0),
}


def _point(op: Operating, dx: np.ndarray) -> LinearizationPoint:
    """The linearisation point of navigators whose errors are ``dx``."""
    C = C_b_n_from_euler(op.pitch, op.roll, op.yaw)
    C_b_m = rotation_matrix_from_rotvec(ALPHA_TRUE)
    omega_m = C_b_m @ op.omega_nb_b
    v_m = imu_velocity_m_from_speed(op.speed, omega_m, R_SENSOR, R_IMU) + [op.slide, 0.0, 0.0]
    v_n = C @ C_b_m.T @ v_m
    # specific force: along-track and centripetal acceleration, plus gravity's reaction
    f_b = C_b_m.T @ np.array([-omega_m[2] * op.speed, op.accel, 0.0]) + C.T @ [0.0, 0.0, G]
    omega_ib_b = op.omega_nb_b + C.T @ (omega_ie_n(LAT) + omega_en_n(LAT, H0, v_n))
    C_s = rotation_matrix_from_rotvec(-dx[em.PHI]) @ C
    C_d = rotation_matrix_from_rotvec(-dx[em.PHI_D]) @ C
    C_b_m_hat = rotation_matrix_from_rotvec(-dx[em.ALPHA]) @ C_b_m
    return linearization_point(
        0.0,
        C_s,
        v_n + dx[em.DV],
        LAT + dx[em.DPOS][0],
        H0 + dx[em.DPOS][2],
        C_d,
        C_b_m_hat,
        np.ascontiguousarray(C_b_m_hat.T),
        (1.0 + dx[em.I_DK]) * op.speed,
        C_s @ (f_b + dx[em.NABLA]),
        omega_ib_b + dx[em.EPS],
        R_SENSOR,
        R_IMU,
        baro_height=H0 + dx[em.I_BARO],  # the reading less the bias estimate
    )


def _dx(rng: np.random.Generator) -> np.ndarray:
    """Every state perturbed, at sizes where second order is far below first."""
    dx = np.zeros(em.N_STATES)
    dx[em.PHI] = rng.normal(size=3) * 1e-4
    dx[em.DV] = rng.normal(size=3) * 1e-2
    dx[em.DPOS] = [1e-7, -1e-7, 0.5]
    dx[em.EPS] = rng.normal(size=3) * 1e-7  # ~0.02 deg/h
    dx[em.NABLA] = rng.normal(size=3) * 1e-3  # ~100 micro-g
    dx[em.PHI_D] = rng.normal(size=3) * 1e-4
    dx[em.DPOS_D] = [1e-7, -1e-7, 0.3]
    dx[em.ALPHA] = rng.normal(size=3) * 1e-4
    dx[em.I_DK] = 1e-4
    dx[em.I_BARO] = 0.3
    return dx


# --- the models as the aligner builds them, and what each H leaves out ------------------
# truncation  all: the central difference leaves O(dx^3); with the sizes above that is
#             < 1e-9 of the largest term, so 1e-6 of it (+ 1e-12 for rounding of
#             velocities of ~15 m/s) is a real check. attitude and baro need nothing else.
# body rate   velocity, nhc: H treats omega_nb_b as a known input. The point recomputes it
#             from the computed attitude, velocity, position (Earth and transport rate)
#             and the gyro residual eps, and it moves the lever-arm velocities by
#             |d omega| |r| (|r_imu| for the constraint, + |r_sensor| for the DR velocity).
# squat       H holds the constraint's known deviation -squat_gain a_forward V constant:
#             a_forward moves with alpha (|f| |alpha|) and nabla, V with dK; in the DR
#             velocity its direction z_m of the DR also turns with phi_D and alpha. The
#             along-track row is orthogonal to z_m and does not see it. Bound:
#             gain V ((|f| |alpha| + |nabla|)(1 + |dK|) + |a_forward| |dK|)
#             (+ |v_squat| (|phi_D| + |alpha|) for the DR velocity).
# slip        the same for the expected rear slip slip_gain omega_z V^2 along x_m:
#             omega_z moves with eps and alpha (|d omega| + |omega| |alpha|), V with dK.
#             Bound: gain V^2 (|d omega| + |omega| |alpha| + 2 |omega_z| |dK|)
#             (+ |v_slip| (|phi_D| + |alpha|) for the DR velocity).
RTOL = 1e-6
ABS_FLOOR = 1e-12

_CFG = AlignerConfig(r_imu_m=tuple(R_IMU), r_sensor_m=tuple(R_SENSOR))


def _models(**changes: object) -> dict[str, ms.MeasurementModel]:
    return {m.name: m for m in ms.measurement_models(dataclasses.replace(_CFG, **changes))}


class Case(NamedTuple):
    model: ms.MeasurementModel
    rate_arm: float = 0.0  # m, see "body rate"
    squat_direction_turns: bool = False  # the velocity's z_m of the DR


_ARM_NHC = float(np.linalg.norm(R_IMU))
_ARM_DR = float(np.linalg.norm(R_IMU) + np.linalg.norm(R_SENSOR))
CASES = {
    "attitude": Case(_models()["attitude"]),
    "baro": Case(_models()["baro"]),
    "velocity_along_track": Case(_models()["velocity"], _ARM_DR),
    "velocity": Case(
        _models(use_nhc=False, nhc_squat_gain=0.0, nhc_expected_slip_gain=0.0)["velocity"],
        _ARM_DR,
    ),
    "velocity_squat": Case(_models(use_nhc=False)["velocity"], _ARM_DR, squat_direction_turns=True),
    "nhc": Case(_models(nhc_squat_gain=0.0, nhc_expected_slip_gain=0.0)["nhc"], _ARM_NHC),
    "nhc_squat": Case(_models()["nhc"], _ARM_NHC),
}


def _squat_gain(model: ms.MeasurementModel) -> float:
    constraint = getattr(model, "constraint", None)
    if constraint is None or getattr(model, "along_track_only", False):
        return 0.0
    return float(constraint.squat_gain)


def _slip_gain(model: ms.MeasurementModel, p: LinearizationPoint) -> float:
    """The known slip's change per unit of ``omega_z V^2`` at p, s^2/m: the gain times the
    slope of ``a_lat tyre_slip_factor(a_lat)`` (H holds the slip constant)."""
    constraint = getattr(model, "constraint", None)
    if constraint is None or getattr(model, "along_track_only", False):
        return 0.0
    a, h = float(p.omega_nb_m[2] * p.speed), 1e-4
    slope = (
        (a + h) * tyre_slip_factor(a + h, constraint.friction)
        - (a - h) * tyre_slip_factor(a - h, constraint.friction)
    ) / (2.0 * h)
    return float(constraint.expected_slip_gain) * abs(slope)


def _tolerance(case: Case, op: Operating, dx: np.ndarray, lin: np.ndarray) -> float:
    p0, pp, pm = _point(op, np.zeros(em.N_STATES)), _point(op, dx), _point(op, -dx)
    tol = RTOL * float(np.max(np.abs(lin))) + ABS_FLOOR
    d_omega = 0.5 * (
        np.linalg.norm(pp.omega_nb_b - p0.omega_nb_b)
        + np.linalg.norm(pm.omega_nb_b - p0.omega_nb_b)
    )
    tol += case.rate_arm * d_omega
    d_alpha = float(np.linalg.norm(dx[em.ALPHA]))
    gain = _squat_gain(case.model)
    if gain:
        dK = abs(dx[em.I_DK])
        f = float(np.linalg.norm(p0.f_n))
        d_aV = op.speed * (
            (f * d_alpha + np.linalg.norm(dx[em.NABLA])) * (1.0 + dK) + abs(p0.a_forward) * dK
        )
        tol += gain * d_aV
        if case.squat_direction_turns:
            v_squat = abs(case.model.constraint.squat_velocity(p0))  # type: ignore[attr-defined]
            tol += v_squat * (np.linalg.norm(dx[em.PHI_D]) + d_alpha)
    slip = _slip_gain(case.model, p0)
    if slip:
        w = float(np.linalg.norm(p0.omega_nb_m))
        dK = abs(dx[em.I_DK])
        tol += slip * op.speed**2 * (d_omega + w * d_alpha + 2.0 * abs(p0.omega_nb_m[2]) * dK)
        if case.squat_direction_turns:
            v_slip = abs(case.model.constraint.slip_velocity(p0))  # type: ignore[attr-defined]
            tol += v_slip * (np.linalg.norm(dx[em.PHI_D]) + d_alpha)
    return tol


BLOCKS = {
    "all": slice(0, em.N_STATES),
    "phi": em.PHI,
    "dv": em.DV,
    "dpos": em.DPOS,
    "eps": em.EPS,
    "nabla": em.NABLA,
    "phi_D": em.PHI_D,
    "dpos_D": em.DPOS_D,
    "alpha": em.ALPHA,
    "dK": em.DK,
    "baro": em.BARO,
}


def _block_of(j: int) -> str:
    return next(b for b, sl in BLOCKS.items() if b != "all" and sl.start <= j < sl.stop)


def _residual(case: Case, op: Operating, H: np.ndarray, dx: np.ndarray) -> tuple[float, float]:
    """``max |(z(dx) - z(-dx)) / 2 - H dx|`` and the case's tolerance for it."""
    model = case.model
    dz = 0.5 * (model.evaluate(_point(op, dx)) - model.evaluate(_point(op, -dx)))
    lin = H @ dx
    return float(np.max(np.abs(dz - lin))), _tolerance(case, op, dx, lin)


def _check(case_name: str, point_name: str, H: np.ndarray | None = None) -> None:
    """Assert ``z(dx) - z(-dx) = 2 H dx`` within the case's tolerance, for three dx, each
    whole and block by block (a block alone is checked against its own tolerance terms:
    a wrong small entry is not hidden by another block's neglected terms)."""
    case, op = CASES[case_name], POINTS[point_name]
    if H is None:
        H = case.model.jacobian(_point(op, np.zeros(em.N_STATES)))
    rng = np.random.default_rng(7)
    for _ in range(3):
        full = _dx(rng)
        for block, sl in BLOCKS.items():
            dx = np.zeros(em.N_STATES)
            dx[sl] = full[sl]
            err, tol = _residual(case, op, H, dx)
            assert err <= tol, (
                f"{case_name} at {point_name}, {block}: |dz - H dx| = {err:.3g} > {tol:.3g}"
            )


@pytest.mark.parametrize("point_name", list(POINTS))
@pytest.mark.parametrize("case_name", list(CASES))
def test_H_against_finite_differences(case_name: str, point_name: str) -> None:
    _check(case_name, point_name)


@pytest.mark.parametrize("point_name", list(POINTS))
@pytest.mark.parametrize("case_name", list(CASES))
def test_negative_control_one_flipped_sign_fails(case_name: str, point_name: str) -> None:
    """The check has teeth: flip the sign of the H entry that moves z most, and it fails."""
    p0 = _point(POINTS[point_name], np.zeros(em.N_STATES))
    H = CASES[case_name].model.jacobian(p0).copy()
    dx = _dx(np.random.default_rng(7))  # the first dx of _check
    i, j = np.unravel_index(np.argmax(np.abs(H * dx)), H.shape)
    H[i, j] = -H[i, j]
    with pytest.raises(AssertionError, match="dz - H dx"):
        _check(case_name, point_name, H)


@pytest.mark.parametrize("point_name", list(POINTS))
@pytest.mark.parametrize(
    "case_name", ["attitude", "baro", "velocity_along_track", "velocity", "nhc"]
)
def test_negative_control_every_entry_that_matters(case_name: str, point_name: str) -> None:
    """Without the squat (whose neglected state dependence, ~1e-5 m/s, is the loosest
    tolerance; H is the same with it), every H entry that moves z by more than 1e-6 (m/s
    or rad) at the first dx is verified: flipped alone, its block's check fails."""
    case, op = CASES[case_name], POINTS[point_name]
    H_ref = case.model.jacobian(_point(op, np.zeros(em.N_STATES)))
    full = _dx(np.random.default_rng(7))
    flipped = 0
    for i, j in zip(*np.nonzero(np.abs(H_ref * full) > 1e-6), strict=True):
        dx = np.zeros(em.N_STATES)
        dx[BLOCKS[_block_of(int(j))]] = full[BLOCKS[_block_of(int(j))]]
        H = H_ref.copy()
        H[i, j] = -H[i, j]
        err, tol = _residual(case, op, H, dx)
        assert err > tol, f"{case_name} at {point_name}: H[{i}, {j}] flipped not detected"
        flipped += 1
    assert flipped >= H_ref.shape[0]  # at least one entry per row


@pytest.mark.parametrize("point_name", list(POINTS))
@pytest.mark.parametrize("case_name", list(CASES))
def test_measure_is_evaluate_jacobian_covariance(case_name: str, point_name: str) -> None:
    """measure() composes the three; the truth satisfies every model (squat aside)."""
    model = CASES[case_name].model
    p = _point(POINTS[point_name], np.zeros(em.N_STATES))
    m = model.measure(p)
    assert m is not None and m.name == model.name
    np.testing.assert_array_equal(m.z, model.evaluate(p))
    np.testing.assert_array_equal(m.H, model.jacobian(p))
    np.testing.assert_array_equal(m.R, model.covariance(p))
    n = m.z.size
    assert m.H.shape == (n, em.N_STATES) and m.R.shape == (n, n)
    np.testing.assert_allclose(m.R, m.R.T, rtol=0.0, atol=0.0)
    assert np.all(np.linalg.eigvalsh(m.R) > 0.0)
    if _squat_gain(model):
        return
    if POINTS[point_name].slide and m.name in ("velocity", "nhc") and n > 1:
        # the slide breaks the constraint: the across-track rows see it, the speed does not
        C_m_n = p.C_b_n_dr @ p.C_m_b
        across = C_m_n[:, 0] @ m.z if n == 3 else m.z[0]
        assert across == pytest.approx(POINTS[point_name].slide, rel=1e-9)
        return
    np.testing.assert_allclose(m.z, 0.0, atol=1e-12)


@pytest.mark.parametrize("point", ["climbing", "turning"])
def test_squat_and_slip_are_the_constraint_deviation(point: str) -> None:
    """The known deviation, squat along z_m and the rear slip along x_m, is removed from
    the constraint's rows (and from the DR velocity along its x_m and z_m); H does not
    change; with the gains 0 nothing is removed."""
    p = _point(POINTS[point], np.zeros(em.N_STATES))
    c = CASES["nhc_squat"].model.constraint  # type: ignore[attr-defined]
    assert c.squat_gain > 0.0 and c.expected_slip_gain > 0.0 and p.speed > 0.0
    squat = -c.squat_gain * p.a_forward * p.speed
    assert c.friction > 0.0
    a_lat = p.omega_nb_m[2] * p.speed
    # outwards: +x_m turning left
    slip = c.expected_slip_gain * p.omega_nb_m[2] * p.speed**2 * tyre_slip_factor(a_lat, c.friction)
    assert c.squat_velocity(p) == pytest.approx(squat)
    assert c.slip_velocity(p) == pytest.approx(slip)
    assert abs(squat) > 1e-3 if point == "climbing" else abs(slip) > 1e-3
    dz = CASES["nhc_squat"].model.evaluate(p) - CASES["nhc"].model.evaluate(p)
    np.testing.assert_allclose(dz, [-slip, -squat], rtol=1e-12, atol=1e-15)
    dz = CASES["velocity_squat"].model.evaluate(p) - CASES["velocity"].model.evaluate(p)
    C_m_n = p.C_b_n_dr @ p.C_m_b
    np.testing.assert_allclose(dz, -C_m_n @ [slip, 0.0, squat], rtol=1e-12, atol=1e-15)
    for a, b in (("nhc", "nhc_squat"), ("velocity", "velocity_squat")):
        np.testing.assert_array_equal(CASES[a].model.jacobian(p), CASES[b].model.jacobian(p))
        np.testing.assert_array_equal(CASES[a].model.covariance(p), CASES[b].model.covariance(p))


def test_measurement_models_follow_the_configuration() -> None:
    assert [m.name for m in ms.measurement_models(_CFG)] == ["attitude", "velocity", "nhc", "baro"]
    assert [
        m.name
        for m in ms.measurement_models(
            dataclasses.replace(_CFG, use_attitude_difference=False, use_baro=False)
        )
    ] == ["velocity", "nhc"]
    vel = _models(use_nhc=False)["velocity"]
    assert isinstance(vel, ms.VelocityDifference) and not vel.along_track_only
    assert isinstance(_models()["velocity"], ms.VelocityDifference)
    assert _models()["velocity"].along_track_only  # type: ignore[attr-defined]
    # the bias is a state (BARO), not noise: the measurement keeps the white noise only
    baro = _models(baro_noise=0.3, baro_bias_sigma=0.4)["baro"]
    assert isinstance(baro, ms.BaroHeight) and baro.sigma_m == pytest.approx(0.3)


def test_models_unavailable_without_their_inputs() -> None:
    p = _point(POINTS["turning"], np.zeros(em.N_STATES))
    models = _models()
    assert models["baro"].measure(dataclasses.replace(p, baro_height=None)) is None
    assert models["baro"].measure(dataclasses.replace(p, baro_height=math.inf)) is None
    assert models["velocity"].measure(dataclasses.replace(p, speed_valid=False)) is None
    nan_v = dataclasses.replace(p, v_n=p.v_n * np.nan)
    for name in ("velocity", "nhc"):
        assert models[name].measure(nan_v) is None
    nan_dr = dataclasses.replace(p, C_b_n_dr=p.C_b_n_dr * np.nan)
    for name in ("attitude", "velocity"):
        assert models[name].measure(nan_dr) is None
    b = models["baro"].measure(dataclasses.replace(p, h=H0 + 1.0))
    assert b is not None and b.z[0] == pytest.approx(1.0) and b.H[0, 8] == 1.0
    assert b.H[0, em.I_BARO] == -1.0


def test_attitude_difference_is_phi_minus_phi_D() -> None:
    C = C_b_n_from_euler(0.1, 0.2, 0.3)
    phi = np.radians([1.0, -0.5, 1.0])  # the coarse-alignment size
    phi_d = phi + np.array([1e-4, -2e-4, 5e-5])
    z = ms.attitude_difference(
        rotation_matrix_from_rotvec(-phi) @ C, rotation_matrix_from_rotvec(-phi_d) @ C
    )
    # first order in phi_D - phi only up to the product (phi x dphi)/2 ~ 4e-6 rad
    np.testing.assert_allclose(z, phi - phi_d, atol=5e-6)


def test_nhc_needs_the_lever_arm_and_builders_reject_nonfinite() -> None:
    p = _point(POINTS["turning"], np.zeros(em.N_STATES))
    # the truth satisfies the constraint at the rear axle (lever arm included, see
    # test_measure_is_evaluate_jacobian_covariance); without it a 0.1 rad/s turn reads
    # 0.135 m/s lateral
    assert abs(ms.nhc_velocity(p.C_b_n, p.v_n, p.C_b_m, p.omega_nb_b, np.zeros(3))[0]) > 0.1
    # the stand-alone builders (used by scripts/covariance_limit.py)
    assert am.nhc_measurement(p.C_b_n, p.v_n * np.nan, p.C_b_m, p.omega_nb_b, R_IMU, 0.1) is None
    assert am.baro_measurement(400.0, float("inf"), 1.0) is None
    b = am.baro_measurement(401.0, 400.0, 1.0)
    assert b is not None and b.z[0] == pytest.approx(1.0) and b.H[0, 8] == 1.0
    assert b.H[0, em.I_BARO] == -1.0


def test_compiled_rows_match_the_interpreted_code() -> None:
    """fill_velocity / fill_nhc compiled against the same source run by Python."""
    import compiled

    if not compiled.ENABLED:
        pytest.skip("numba switched off: only the interpreted code exists")
    p = _point(POINTS["climbing"], _dx(np.random.default_rng(3)))
    for fill, args, m in (
        (ms.fill_velocity, (p.v_n, p.C_b_n_dr, p.v_imu_m, p.speed, p.C_m_b, p.lever_alpha), 3),
        (ms.fill_nhc, (p.C_b_n, p.v_n, p.C_b_m, p.omega_nb_b, R_IMU), 2),
    ):
        zc, Hc, zp, Hp = np.zeros(m), np.zeros((m, 25)), np.zeros(m), np.zeros((m, 25))
        assert fill(zc, Hc, *args) and fill.py_func(zp, Hp, *args)
        # same operations in the same order: 1e-9 relative is the contract
        np.testing.assert_allclose(zc, zp, rtol=1e-9, atol=0.0)
        np.testing.assert_allclose(Hc, Hp, rtol=1e-9, atol=0.0)
        assert np.count_nonzero(Hp) >= 3 * m


@pytest.mark.parametrize("point_name", sorted(POINTS))
def test_compiled_models_match_the_interpreted_code(point_name: str) -> None:
    """Every model's kernel and the linearisation point's, compiled, against the same
    source run by Python: the filter runs the compiled ones, the tests' finite
    differences would not see a compiler's difference."""
    import compiled
    from align.linearization import _point_f

    if not compiled.ENABLED:
        pytest.skip("numba switched off: only the interpreted code exists")
    p = _point(POINTS[point_name], _dx(np.random.default_rng(5)))
    args = (
        p.C_b_n,
        p.v_n,
        0.7,
        p.h,
        p.C_b_m,
        p.speed,
        p.f_n,
        p.omega_nb_b,
        R_SENSOR,
        R_IMU,
    )
    for c, q in zip(_point_f(*args), _point_f.py_func(*args), strict=True):
        np.testing.assert_allclose(c, q, rtol=1e-12, atol=1e-300)
    expected = np.array([0.03, 0.0, -0.02])
    cases = [
        (ms.fill_attitude, 3, (p.C_b_n, p.C_b_n_dr, 1e-4)),
        (ms.fill_constraint, 2, (p.C_b_n, p.v_n, p.C_b_m, p.omega_nb_b, R_IMU, expected, 0.1, 0.2)),
    ]
    for m in (1, 3):
        velocity = (p.v_n, p.C_b_n_dr, p.C_m_b, p.v_imu_m, p.v_imu_m_lin, p.speed_lin)
        cases.append(
            (ms.fill_velocity_difference, m, (*velocity, p.lever_alpha, expected, 0.1, 0.2, 0.3))
        )
    for fill, m, inputs in cases:
        out_c = [np.zeros(m), np.zeros((m, em.N_STATES)), np.zeros((m, m))]
        out_p = [np.zeros(m), np.zeros((m, em.N_STATES)), np.zeros((m, m))]
        assert fill(*out_c, *inputs) and fill.py_func(*out_p, *inputs)
        for c, q in zip(out_c, out_p, strict=True):
            np.testing.assert_allclose(c, q, rtol=1e-12, atol=1e-300)
        assert np.count_nonzero(out_p[1]) >= 2 * m


def test_velocity_noise_along_track_only_where_the_sensor_measures() -> None:
    # R: the aiding noise along the vehicle axis, the constraint's across it; the explicit
    # constraint being on leaves only the along-track row (no information counted twice)
    rng = np.random.default_rng(3)
    m = ms.Measurement("velocity", rng.normal(size=3), rng.normal(size=(3, em.N_STATES)), np.eye(3))
    C_m_n = rotation_matrix_from_rotvec(np.array([0.02, -0.01, 0.6]))
    right, fwd, up = C_m_n.T
    full = am.velocity_noise_along_track(m, C_m_n, 0.1, 0.02, 0.05, along_track_only=False)
    assert fwd @ full.R @ fwd == pytest.approx(0.1**2)
    assert right @ full.R @ right == pytest.approx(0.02**2)
    assert up @ full.R @ up == pytest.approx(0.05**2)
    assert right @ full.R @ fwd == pytest.approx(0.0, abs=1e-15)
    one = am.velocity_noise_along_track(m, C_m_n, 0.1, 0.02, 0.05, along_track_only=True)
    assert one.z.shape == (1,) and one.H.shape == (1, em.N_STATES)
    assert one.z[0] == pytest.approx(fwd @ m.z)
    assert one.R[0, 0] == pytest.approx(0.1**2)
    # H: the rows projected on the axis, plus the axis's own turn where the difference
    # has a part across it (only on the DR attitude and the installation) ...
    turn = one.H[0] - fwd @ m.H
    np.testing.assert_allclose(turn[em.PHI_D], -np.cross(fwd, m.z), rtol=1e-12)
    others = np.ones(em.N_STATES, bool)
    others[em.PHI_D] = others[em.ALPHA] = False
    assert np.all(turn[others] == 0.0) and np.any(turn[em.ALPHA] != 0.0)
    # ... which vanishes for a difference along the axis
    along = ms.Measurement("velocity", 2.0 * fwd, m.H, m.R)
    one = am.velocity_noise_along_track(along, C_m_n, 0.1, 0.02, 0.05, along_track_only=True)
    np.testing.assert_allclose(one.H[0], fwd @ m.H, rtol=0.0, atol=1e-15)


def test_constraint_sigma_grows_with_lateral_acceleration() -> None:
    lat0, vert = constraint_sigmas(0.0, 0.0, 15.0, 0.02, 0.05, 0.004, 0.0025)
    assert (lat0, vert) == (pytest.approx(0.02), pytest.approx(0.05))
    # a 0.3 g turn at 12.1 m/s (omega 0.243 rad/s): rear slip ~0.6 deg -> ~0.14 m/s sideways
    lat, _ = constraint_sigmas(0.243, 0.0, 12.1, 0.02, 0.05, 0.004, 0.0025)
    assert 0.12 < lat < 0.16
    assert constraint_sigmas(-0.243, 0.0, 12.1, 0.02, 0.05, 0.004, 0.0025)[0] == pytest.approx(lat)


@pytest.mark.parametrize("slip", [1e-5, 0.1, 0.3, 0.6, 1.0, 2.0])
def test_tyre_slip_factor_is_the_magic_formula(slip: float) -> None:
    """At the normalised slip angle ``B alpha`` the magic formula's lateral force is
    ``u = sin(C atan(B alpha))`` of the friction limit; its slope at 0 is C, so the slip
    angle over the linear model's at that force is ``C B alpha / u``."""
    mu, shape = 0.9, LATERAL_SHAPE_FACTOR
    u = math.sin(shape * math.atan(slip))
    a_lat = u * mu * G0
    assert tyre_slip_factor(a_lat, mu) == pytest.approx(shape * slip / u, rel=1e-7)
    assert tyre_slip_factor(-a_lat, mu) == tyre_slip_factor(a_lat, mu)


def test_tyre_slip_factor_limits() -> None:
    assert tyre_slip_factor(0.0, 0.9) == 1.0
    assert tyre_slip_factor(2.0, 0.0) == 1.0  # no friction given: the linear tyre
    # beyond the limit the tyres slide: the factor of the peak, C tan(pi / 2C) / 1
    peak = LATERAL_SHAPE_FACTOR * math.tan(math.pi / (2.0 * LATERAL_SHAPE_FACTOR))
    assert tyre_slip_factor(20.0, 0.9) == pytest.approx(peak)
    factors = [tyre_slip_factor(a, 0.9) for a in np.linspace(0.0, 8.8, 50)]
    assert np.all(np.diff(factors) > 0.0)
    # the lateral sigma grows with it: a 0.5 g turn at 10 m/s
    lin, _ = constraint_sigmas(0.49, 0.0, 10.0, 0.02, 0.05, 0.00035, 0.001)
    tyre, _ = constraint_sigmas(0.49, 0.0, 10.0, 0.02, 0.05, 0.00035, 0.001, 0.9)
    turn = 0.00035 * 0.49 * 100.0
    assert tyre == pytest.approx(math.hypot(0.02, turn * tyre_slip_factor(4.9, 0.9)))
    assert tyre > lin


def test_constraint_sigma_vertical_grows_with_longitudinal_acceleration() -> None:
    # braking at 0.5 g from 20 m/s: the body dives ~0.7 deg -> ~0.25 m/s out of plane
    _, vert = constraint_sigmas(0.0, -4.9, 20.0, 0.02, 0.05, 0.0025, 0.0025)
    assert 0.2 < vert < 0.3
    assert constraint_sigmas(0.0, 4.9, 20.0, 0.02, 0.05, 0.0025, 0.0025)[1] == pytest.approx(vert)
