"""Virtual sensors on analytic truth: IMU at rest, radar vs odometer under wheel slip,
error models against their parameters, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from align import earth
from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.scenario import parse_scenario
from vehiclesim.sensors import SensorSuite, VirtualRadar
from vehiclesim.sensors.imu_errors import G0, ImuErrors, NormalStream, apply_imu_errors
from vehiclesim.truth import analytic as ft
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.truth_row import TruthRow


def _scenario(**sensors):
    base = {"imu": {"installation_arcmin": [0.0, 0.0, 0.0]}}
    for k, v in sensors.items():
        base.setdefault(k, {}).update(v)
    return parse_scenario(
        {
            "name": "sensors",
            "duration_s": 60,
            "route": {"segments": [{"length_m": 100}]},
            "speed_profile": [{"t_s": 0, "speed_mps": 0}],
            "sensors": base,
        }
    )


def _run(motion, duration_s, sc=None, seed=0, ideal=True):
    sc = sc or _scenario()
    tb = TruthBuilder(sc)
    suite = SensorSuite(sc, seed, ideal=ideal)
    out, rows = [], []
    for s in motion.states(duration_s, sc.physics.rate_hz):
        r = tb.step(s)
        msgs = suite.step(s, r)
        out.extend(msgs)
        rows.extend([r] * len(msgs))
    return out, rows, suite


def _speeds(msgs, source):
    return np.array([m.speed for m in msgs if isinstance(m, SpeedSample) and m.source == source])


def test_imu_at_rest_reads_gravity_up_and_earth_rate():
    """ENU-aligned body (yaw 0, level, no installation angles): f = (0, 0, +g) and
    omega_ib = (0, Omega cos L, Omega sin L)."""
    msgs, rows, _ = _run(ft.stationary(0.0, 0.0, 0.0), 1.0)
    imu = [(m, r) for m, r in zip(msgs, rows, strict=True) if isinstance(m, ImuSample)]
    assert len(imu) == 200
    for m, r in imu:
        dt = 1.0 / 200
        L = r.imu_lat
        g = earth.gravity(L, r.imu_h)
        # 1e-12 relative: only rounding separates the two computations
        np.testing.assert_allclose(m.dv_b / dt, [0, 0, g], atol=1e-12 * g)
        w = earth.OMEGA_IE
        np.testing.assert_allclose(
            m.dtheta_b / dt, [0, w * math.cos(L), w * math.sin(L)], atol=1e-12 * w
        )


def test_purely_lateral_velocity_gives_zero_radar_speed():
    msgs, _, _ = _run(ft.lateral_drift(speed_mps=3.0, yaw_deg=25.0), 2.0)
    v = _speeds(msgs, "radar")
    assert v.size == 101
    np.testing.assert_allclose(v, 0.0, atol=1e-12)


@pytest.mark.parametrize("slip", [0.4, -1.0])  # rear wheels spinning; locked
def test_radar_blind_to_wheel_slip_odometer_not(slip):
    motion = ft.VehicleMotion(forward=ft.Profile(12.0), rear_slip_ratio=lambda t: slip)
    msgs, _, _ = _run(motion, 1.0)
    np.testing.assert_allclose(_speeds(msgs, "radar"), 12.0, rtol=1e-12)
    np.testing.assert_allclose(_speeds(msgs, "odometer"), 12.0 * (1 + slip), rtol=1e-12)


def test_radar_speed_at_its_mounting_point_in_a_turn():
    """Against a finite difference of the radar point's world position, projected on y_m."""
    r_radar = (0.6, 2.5, 0.2)
    sc = _scenario(radar={"lever_arm_m": r_radar})
    motion = ft.sinusoidal()
    msgs, rows, _ = _run(motion, 2.0, sc)
    radar = [
        (m, r)
        for m, r in zip(msgs, rows, strict=True)
        if isinstance(m, SpeedSample) and m.source == "radar"
    ]
    h = 1e-4
    for m, r in radar[::10]:

        def p_radar(t):
            # lever-arm part of the radar point's position; the origin moves with v_w
            return motion.state(t).C_m_w @ np.array(r_radar)

        v_o = motion.state(m.t).v_w
        v_p = v_o + (p_radar(m.t + h) - p_radar(m.t - h)) / (2 * h)
        expected = r.C_m_n[:, 1] @ v_p
        # central difference error ~ h^2 * |d3/dt3| ~ 1e-8 m/s
        assert m.speed == pytest.approx(expected, abs=1e-6)


def test_message_order_and_rates():
    msgs, _, _ = _run(ft.stationary(), 1.0)
    at_1s = [m for m in msgs if m.t == 1.0]
    assert [type(m) for m in at_1s] == [ImuSample, SpeedSample, SpeedSample, BaroSample]
    assert [m.source for m in at_1s[1:3]] == ["radar", "odometer"]
    counts = {k: sum(isinstance(m, k) for m in msgs) for k in (ImuSample, BaroSample)}
    assert counts == {ImuSample: 200, BaroSample: 11}  # imu from t = 5 ms; baro from t = 0


def test_ideal_switches_every_error_off():
    msgs, rows, suite = _run(ft.sinusoidal(), 1.0, _scenario(), seed=3, ideal=True)
    assert suite.true_errors.imu.is_ideal
    baro = [(m, r) for m, r in zip(msgs, rows, strict=True) if isinstance(m, BaroSample)]
    assert all(m.height == r.imu_h for m, r in baro)


def test_same_seed_same_bits_other_seed_differs():
    def flat(seed):
        msgs, _, _ = _run(ft.sinusoidal(), 1.0, seed=seed, ideal=False)
        return np.concatenate(
            [
                np.concatenate([m.dtheta_b, m.dv_b])
                if isinstance(m, ImuSample)
                else [m.speed if isinstance(m, SpeedSample) else m.height]
                for m in msgs
            ]
        )

    a, b, c = flat(7), flat(7), flat(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_imu_biases_as_drawn():
    """Without noise, measured minus true increments over a static run are exactly the
    drawn bias times dt (scale factors and misalignment applied to the true part)."""
    sc = _scenario(
        imu={
            "gyro_arw_deg_per_sqrt_h": 0.0,
            "accel_vrw_g_per_sqrt_hz": 0.0,
            "gyro_scale_factor_sigma_ppm": 100.0,
            "axis_misalignment_sigma_arcsec": 20.0,
        }
    )
    tb = TruthBuilder(sc)
    suite = SensorSuite(sc, 11, ideal=False)
    e = suite.true_errors.imu
    assert np.all(e.gyro_bias_b != 0) and np.all(e.gyro_scale_factor != 0)
    for s in ft.stationary(10.0, 1.0, 2.0).states(0.5, 400):
        for m in suite.step(s, tb.step(s)):
            if isinstance(m, ImuSample):
                g_true, a_true = suite.imu.last_true
                dt = 1.0 / 200
                np.testing.assert_allclose(
                    m.dtheta_b - e.gyro_matrix @ g_true, e.gyro_bias_b * dt, rtol=1e-9, atol=1e-18
                )
                np.testing.assert_allclose(
                    m.dv_b - e.accel_matrix @ a_true, e.accel_bias_b * dt, rtol=1e-9, atol=1e-16
                )


def test_drawn_constants_follow_their_sigmas():
    sc = _scenario()
    cfg = sc.sensors.imu
    n = 2000
    gb = np.array([ImuErrors.draw(cfg, np.random.default_rng(i)).gyro_bias_b for i in range(n)])
    ab = np.array([ImuErrors.draw(cfg, np.random.default_rng(i)).accel_bias_b for i in range(n)])
    # std of a std estimate from 6000 normal draws: 0.9 %; 5 % is > 5 sigma
    assert np.std(gb) == pytest.approx(0.03 * math.pi / 180 / 3600, rel=0.05)
    assert np.std(ab) == pytest.approx(1e-4 * G0, rel=0.05)


def _allan(rate: np.ndarray, m: int) -> float:
    """Non-overlapping Allan deviation of a rate series at cluster size m."""
    k = rate.size // m
    means = rate[: k * m].reshape(k, m).mean(axis=1)
    return float(np.sqrt(0.5 * np.mean(np.diff(means) ** 2)))


@pytest.mark.slow
def test_arw_and_vrw_from_allan_deviation_of_a_static_hour():
    sc = _scenario()
    cfg = sc.sensors.imu
    e = ImuErrors.draw(cfg, np.random.default_rng(5))
    n, dt = 3600 * 200, 1.0 / 200
    normals = NormalStream(np.random.default_rng(6), 6, block=65536).take(n)
    g, a = apply_imu_errors(np.zeros((n, 3)), np.zeros((n, 3)), dt, e, normals)
    arw = _allan(g[:, 0] / dt, 200)  # white rate noise: sigma(tau = 1 s) = N
    vrw = _allan(a[:, 1] / dt, 200)
    # 3600 clusters: relative std of the estimate ~1.2 %; brief: within 10 %
    assert arw == pytest.approx(cfg.gyro_arw_deg_per_sqrt_h * math.pi / 180 / 60, rel=0.10)
    assert vrw == pytest.approx(cfg.accel_vrw_g_per_sqrt_hz * G0, rel=0.10)


def test_per_sample_error_path_matches_batch_model():
    sc = _scenario(
        imu={
            "gyro_scale_factor_sigma_ppm": 50.0,
            "accel_scale_factor_sigma_ppm": 80.0,
            "axis_misalignment_sigma_arcsec": 10.0,
        }
    )
    tb = TruthBuilder(sc)
    suite = SensorSuite(
        sc,
        {
            "imu": np.random.default_rng(1),
            "radar": np.random.default_rng(2),
            "odometer": np.random.default_rng(3),
            "baro": np.random.default_rng(4),
        },
        ideal=False,
    )
    meas, true = [], []
    for s in ft.sinusoidal().states(0.5, 400):
        for m in suite.step(s, tb.step(s)):
            if isinstance(m, ImuSample):
                meas.append(np.concatenate([m.dtheta_b, m.dv_b]))
                true.append(np.concatenate(suite.imu.last_true))
    meas, true = np.array(meas), np.array(true)
    # the suite consumed the imu generator for the constants first: replay that
    rng = np.random.default_rng(1)
    e = ImuErrors.draw(sc.sensors.imu, rng)
    normals = NormalStream(rng, 6).take(len(meas))
    g, a = apply_imu_errors(true[:, :3], true[:, 3:], 1.0 / 200, e, normals)
    np.testing.assert_allclose(meas, np.hstack([g, a]), rtol=1e-12, atol=1e-17)


def _static_row(t: float) -> TruthRow:
    s = ft.straight(speed_mps=10.0).state(0.0)
    return TruthRow(
        t,
        0.6,
        1.9,
        100.0,
        s.v_w,
        s.C_m_w,
        s.omega_wm_m,
        0.6,
        1.9,
        100.0,
        s.v_w,
        s.C_m_w,
        s.wheels,
        0.0,
        False,
    )


@pytest.mark.slow
def test_radar_scale_factor_is_gauss_markov_with_its_correlation_time():
    """AR(1) fit of dK sampled every 10 s over 3e5 s (1000 correlation times): the
    estimate's relative std is sqrt(2 tau / T) = 4.5 %; brief: within 20 % of 300 s."""
    cfg = RadarConfig(rate_hz=1, scale_factor_sigma=1e-3, scale_factor_correlation_s=300.0)
    radar = VirtualRadar(cfg, 1, np.random.default_rng(9))
    for k in range(30000):
        radar.step(_static_row(10.0 * k))
    _t, dK = radar.dK_series()
    rho = np.sum(dK[1:] * dK[:-1]) / np.sum(dK[:-1] ** 2)
    tau = -10.0 / math.log(rho)
    assert tau == pytest.approx(300.0, rel=0.20)
    # stationary sigma: ~500 independent samples, relative std ~3 %
    assert np.std(dK) == pytest.approx(1e-3, rel=0.10)


@pytest.mark.slow
def test_odometer_scale_factor_and_radar_noise_as_configured():
    sc = _scenario(
        radar={"scale_factor_sigma": 0.0, "noise_mps": 0.1},
        odometer={"scale_factor_sigma": 0.01, "noise_mps": 0.0},
    )
    msgs, _, suite = _run(ft.straight(speed_mps=10.0), 20.0, sc, seed=4, ideal=False)
    odo = _speeds(msgs, "odometer")
    np.testing.assert_allclose(
        odo, 10.0 * (1 + suite.true_errors.odometer_scale_factor), rtol=1e-12
    )
    radar = _speeds(msgs, "radar")
    # 1001 samples: std of the std estimate ~2.2 %; 10 % margin
    assert np.std(radar - 10.0) == pytest.approx(0.1, rel=0.10)


def test_gauss_markov_steps_of_a_block_are_those_one_by_one():
    """``steps`` (one compiled pass) from a fresh error and from one already stepped: the
    values, the held value and the history of ``step`` called for each, bit for bit."""
    from vehiclesim.sensors.base import GaussMarkovError

    rng = np.random.default_rng(9)
    t = np.cumsum(rng.uniform(0.01, 0.03, 300)).tolist()
    n = rng.standard_normal(300).tolist()
    one, block = GaussMarkovError(0.002, 40.0), GaussMarkovError(0.002, 40.0)
    expected = [one.step(ti, ni) for ti, ni in zip(t, n, strict=True)]
    got = block.steps(t[:7], n[:7]) + block.steps([], []) + block.steps(t[7:], n[7:])
    assert got == expected and block.value == one.value
    assert all(np.array_equal(a, b) for a, b in zip(one.series(), block.series(), strict=True))
    assert expected[0] == 0.002 * n[0]  # the first from the stationary distribution
