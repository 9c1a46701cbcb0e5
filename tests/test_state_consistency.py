"""Per-state honesty: each estimated state against its truth and its own sigma."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from vehiclesim.output.consistency import WARN_OUTSIDE_S, RideAngles, StateConsistency
from vehiclesim.output.table import TrueSensorValues
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft


def _estimate(t: float, alpha_x: float, alpha_sigma_x: float, eps_sigma: float) -> object:
    f = SimpleNamespace(
        t=t,
        alpha=np.array([alpha_x, 0.0, 0.0]),
        alpha_sigma=np.array([alpha_sigma_x, 1e-3, 1e-3]),
        eps=np.zeros(3),
        eps_sigma=np.full(3, eps_sigma),
        nabla=np.zeros(3),
        nabla_sigma=np.full(3, 1e-3),
        dK=0.0,
        dK_sigma=1e-3,
        baro_bias=0.0,
        baro_bias_sigma=2.0,
    )
    truth = SimpleNamespace(row=None, baro_bias_true=0.0)
    return SimpleNamespace(filter=f, truth=truth, dk_true=0.0)


def test_a_state_outside_3_sigma_too_long_warns_once_and_unobserved_states_are_marked() -> None:
    true = TrueSensorValues(np.zeros(3), np.zeros(3), np.zeros(3))
    sc = StateConsistency(true, "radar")
    events = []
    for k in range(600):  # 60 s at 10 Hz; alpha_x 4 sigma off from t = 10 s on
        t = 0.1 * k
        events += sc.add(_estimate(t, 4e-4 if t >= 10.0 else 0.0, 1e-4 * (1 - k / 1200), 1e-6))
    report = sc.report()
    x = report["installation_x"]
    assert x["warning"] and x["longest_outside_from_s"] == pytest.approx(10.0)
    assert x["longest_outside_3sigma_s"] > WARN_OUTSIDE_S
    assert x["error_over_sigma"] == pytest.approx(4e-4 / (1e-4 * (1 - 599 / 1200)))
    assert [e[0] for e in events] == [pytest.approx(10.0 + WARN_OUTSIDE_S + 0.1, abs=0.11)]
    assert "installation x outside its 3 sigma" in events[0][1]
    # installation y is never updated; the gyro drifts kept their prior sigma
    assert report["installation_y"]["status"] == "not estimated"
    assert report["gyro_drift_x"]["status"] == "unobserved"
    assert x["status"] == "estimated"


def test_a_shared_consistency_scores_each_estimate_once() -> None:
    """The summary and the recording share one StateConsistency: the second add of the
    same estimate returns the first one's events and changes nothing."""
    true = TrueSensorValues(np.zeros(3), np.zeros(3), np.zeros(3))
    once, twice = StateConsistency(true, "radar"), StateConsistency(true, "radar")
    events_once, events_twice = [], []
    for k in range(600):
        t = 0.1 * k
        est = _estimate(t, 4e-4 if t >= 10.0 else 0.0, 1e-4, 1e-6)
        events_once += once.add(est)
        first = twice.add(est)
        assert twice.add(est) == first
        events_twice += first
    assert events_once == events_twice and len(events_once) == 1
    assert once.report() == twice.report()
    assert twice.tracks["installation_x"].n == 600
    # another estimate object, even with the same values, is scored again
    twice.add(_estimate(60.0, 0.0, 1e-4, 1e-6))
    twice.add(_estimate(60.0, 0.0, 1e-4, 1e-6))
    assert twice.tracks["installation_x"].n == 602


def test_odometer_runs_score_the_odometer_scale_factor(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=6.0, **{"alignment.aiding": "odometer"})
    motion = ft.VehicleMotion(forward=ft.Profile(c0=8.0))
    s = run_scenario(
        sc,
        seed=2,
        out_dir=tmp_path,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    assert "radar_scale_factor_ppm" not in s and "radar_scale_factor" not in s["states"]
    truth_ppm = s["odometer_scale_factor_ppm"]["truth"]
    assert truth_ppm is not None and truth_ppm != 0.0
    state = s["states"]["odometer_scale_factor"]
    assert state["error"] == pytest.approx(s["odometer_scale_factor_ppm"]["estimate"] - truth_ppm)
    baro = s["states"]["baro_bias"]  # scored against the barometer's own drawn bias
    assert baro["unit"] == "m" and baro["error"] is not None and baro["sigma"] > 0.0


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_ride_angles_give_the_installation_the_velocity_sees() -> None:
    """A body pitched nose-up by theta over a level path: the rear axle's velocity in m
    points theta below y_m (beta_z = -tan theta), so the constraint sees alpha_x + theta
    less what the squat model explains of it: gain f_y, where the specific force along
    y_m f_y = a cos theta + g sin theta (gravity along the pitched axis, as the filter's
    a_forward has it). Under acceleration the model's own squat pitch cancels to first
    order."""
    gain, g = 0.0036, 9.80665
    configured = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)

    def expected(theta: float, a: float) -> float:
        return np.tan(theta) - gain * (a * np.cos(theta) + g * np.sin(theta))

    theta = np.radians(0.5 / 60.0)
    ride = RideAngles(squat_gain=gain)
    for k in range(50):  # level cruise at 15 m/s, pitched by theta
        ride.add(0.1 * k, _rot_x(theta), np.array([0.0, 15.0, 0.0]))
    np.testing.assert_allclose(
        ride.installation(configured) - configured, [expected(theta, 0.0), 0.0, 0.0], atol=1e-12
    )
    a = 2.0  # m/s^2 forward, the body pitched nose-up by the model's gain * a
    squat = RideAngles(squat_gain=gain)
    for k in range(50):
        squat.add(0.1 * k, _rot_x(gain * a), np.array([0.0, 5.0 + a * 0.1 * k, 0.0]))
    residual = squat.installation(configured)[0] - configured[0]
    assert residual == pytest.approx(expected(gain * a, a), abs=1e-12)
    assert abs(residual) < 0.05 * gain * a  # the squat is the constraint's, not alpha's
    assert squat.n == 49
    np.testing.assert_array_equal(RideAngles().installation(configured), configured)  # not moved


def test_ride_angles_leave_out_slides_and_the_modelled_turn_slip() -> None:
    """The installation z the velocity sees is the crab angle the constraint model does not
    explain: in a steady turn the rear axle slides outwards by expected_slip_gain omega_z V^2
    (the model's, so alpha_z keeps its configured value), and a 5 s slide at 5 deg in a
    60 s cruise must not move it (the mean would, by 25')."""
    gain, speed, omega_z, offset = 0.0035, 15.0, 0.1, np.radians(1.0 / 60.0)
    configured = np.radians(np.array([3.0, 10.0, 5.0]) / 60.0)
    ride = RideAngles(expected_slip_gain=gain)
    for k in range(600):
        t = 0.1 * k
        crab = offset + (np.radians(5.0) if 20.0 <= t < 25.0 else 0.0)
        v_x = speed * np.tan(crab) + gain * omega_z * speed**2
        ride.add(t, np.eye(3), np.array([v_x, speed, 0.0]), omega_z)
    seen = ride.installation(configured) - configured
    np.testing.assert_allclose(seen, [0.0, 0.0, offset], atol=1e-12)
    assert ride.n == 599


def test_ride_angles_median_is_numpys_at_every_step() -> None:
    """The running median (kept in sorted lists) equals np.median of every ride angle so
    far, at every update, odd and even counts alike."""
    rng = np.random.default_rng(7)
    ride = RideAngles()
    configured = np.zeros(3)
    beta_x, beta_z = [], []
    for k in range(1, 301):
        v = np.array([rng.normal(0.0, 0.05), 15.0 + rng.normal(0.0, 0.1), rng.normal(0.0, 0.02)])
        ride.add(0.1 * k, np.eye(3), v)
        if k > 1:  # the first sample only starts the acceleration
            beta_x.append(v[0] / v[1])
            beta_z.append(v[2] / v[1])
            seen = ride.installation(configured)
            assert seen[2] == np.median(beta_x) and seen[0] == -np.median(beta_z)
