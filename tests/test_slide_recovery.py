"""The driver's grip: steering held within the front tyres' grip, and a slide caught by
countersteer and a lifted throttle (vehiclesim.physics.driver). The kernels on given
states, then the real PyBullet car after a throttle burst on ice, with and without."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vehiclesim.physics.driver import Driver, gains_from_params
from vehiclesim.physics.driver_laws import travel_angle
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.physics.vehicle import VehicleParams, peak_slip_angle, static_loads, tyre_forces
from vehiclesim.scenario import Scenario, parse_scenario

PARAMS = VehicleParams()
MU_ICE = 0.12


def test_peak_slip_angle_is_where_the_cornering_force_peaks_and_scales_with_mu() -> None:
    for wheel in (0, 2):
        fz = static_loads(PARAMS)[wheel]
        for mu in (0.9, 0.3, MU_ICE):
            ta = np.linspace(1e-5, 0.4, 40001)
            fy = np.abs([tyre_forces(PARAMS, fz, mu, 0.0, t, wheel)[1] for t in ta])
            sampled = math.atan(ta[int(np.argmax(fy))])
            assert peak_slip_angle(PARAMS, fz, mu, wheel) == pytest.approx(sampled, abs=2e-5)
        ratio = peak_slip_angle(PARAMS, fz, MU_ICE, wheel) / peak_slip_angle(PARAMS, fz, 0.9, wheel)
        # proportional to mu but for the load sensitivity of the peak force
        assert ratio == pytest.approx(MU_ICE / 0.9, rel=0.02)


def test_travel_angle_in_a_turn_without_slip_is_the_bicycle_steering_angle() -> None:
    L, kappa, v, yaw = 2.7, 1.0 / 40.0, 15.0, 0.7
    C = np.array(
        [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1]]
    )
    v_w = C @ np.array((0.0, v, 0.0))  # the rear axle rolls straight along the body
    omega = np.array((0.0, 0.0, v * kappa))
    assert travel_angle(C, v_w, omega, L) == pytest.approx(math.atan(L * kappa), abs=1e-12)
    assert travel_angle(C, v_w, omega, 0.0) == pytest.approx(0.0, abs=1e-12)
    slid = C @ np.array((-0.1 * v, v, 0.0))  # rear axle sliding to the left: + side slip
    assert travel_angle(C, slid, omega, 0.0) == pytest.approx(math.atan(0.1), abs=1e-12)


def _ice_scenario(events: list[dict] | None = None, duration_s: float = 34.0) -> Scenario:
    # 0 -> 12 m/s in 15 s (90 m), ice from s = 100 m; an ISO class B road: without its
    # unevenness a straight drive has nothing to start a yaw from
    return parse_scenario(
        {
            "name": "slide",
            "duration_s": duration_s,
            "origin": {"heading_deg": 90.0},
            "route": {"segments": [{"length_m": 700.0}]},
            "speed_profile": [
                {"t_s": 0.0, "speed_mps": 0.0},
                {"t_s": 15.0, "speed_mps": 12.0},
                {"t_s": duration_s, "speed_mps": 12.0},
            ],
            "terrain": {
                "roughness_rms_m": 0.0,
                "road_class": "B",
                "patches": [{"s_start_m": 100.0, "s_end_m": 600.0, "mu": MU_ICE}],
            },
            "chassis_control": {"traction_control": "off"},
            "events": events or [],
            "sensors": {"ideal": True},
        }
    )


def _driver_on_ice() -> Driver:
    sc = _ice_scenario()
    return Driver.from_scenario(sc, RoutePath.from_scenario(sc.route, 0.0))


def _hold(d: Driver, s: float, lat: float, v: float, yaw_rate: float, front: float, rear: float):
    """The driver's output after 1 s in one state (past the steering rate limit): on the
    route (built heading north), at route distance s and lat m left of it."""
    out = None
    for k in range(400):
        out = d.step(20.0 + k / 400.0, -lat, s, 0.0, v, yaw_rate, 0.0, front, rear)
    return out


def test_the_steering_stays_within_the_front_tyres_grip_window() -> None:
    _, tg = gains_from_params(PARAMS)
    half = tg.peak_slip_per_mu_rad * MU_ICE
    d = _driver_on_ice()
    # on ice at s = 300 m, 4 m right of the line: the path controller asks for far more
    # left steer than ice holds; the window keeps it within the front's grip
    front = math.radians(0.5)
    out = _hold(d, 300.0, -4.0, 12.0, 0.0, front, 0.0)
    assert out.steer_rad == pytest.approx(front + half, abs=1e-9)
    # the same offset on the dry road before the ice: no window in the way
    out = _hold(_driver_on_ice(), 30.0, -4.0, 12.0, 0.0, front, 0.0)
    assert out.steer_rad > front + 3.0 * half


def test_in_a_slide_the_driver_lifts_and_countersteers_against_the_rotation() -> None:
    _, tg = gains_from_params(PARAMS)
    rear_peak = tg.rear_peak_slip_per_mu_rad * MU_ICE
    front = math.radians(3.0)
    d = _driver_on_ice()
    gripping = _hold(d, 300.0, 0.0, 11.0, 0.0, front, 0.5 * rear_peak)
    assert gripping.throttle > 0.0  # below the speed target, rear within its grip
    # the rear beyond twice its peak, the car rotating right: throttle off, and the
    # front's slip angle set to push the nose left (steer beyond its travel direction)
    out = _hold(_driver_on_ice(), 300.0, 0.0, 11.0, -0.3, front, 2.5 * rear_peak)
    assert out.throttle == 0.0
    assert out.steer_rad == pytest.approx(front + tg.peak_slip_per_mu_rad * MU_ICE, abs=1e-9)


def _largest_side_slip_deg(sc: Scenario, grip: bool) -> float:
    sim = PhysicsSim(sc, 0)
    if not grip:
        d = sim.driver
        tg = dataclasses.replace(
            d.steer_gains, peak_slip_per_mu_rad=math.inf, rear_peak_slip_per_mu_rad=math.inf
        )
        sim.driver = dataclasses.replace(d, steer_gains=tg)
    sim.settle()
    worst = 0.0
    for _ in range(round(sc.duration_s / sim.dt)):
        st = sim.step()
        v_m = st.C_m_w.T @ st.v_w
        if math.hypot(v_m[0], v_m[1]) > 2.0:
            worst = max(worst, abs(math.degrees(math.atan2(-v_m[0], v_m[1]))))
    sim.close()
    return worst


@pytest.fixture(scope="module")
def burst_on_ice() -> Scenario:
    # a quarter throttle for 1.5 s on ice: the rear wheels spin up to slip ~1.8
    return _ice_scenario([{"t_s": 20.0, "duration_s": 1.5, "kind": "throttle", "magnitude": 0.25}])


def test_a_throttle_burst_on_ice_is_caught(burst_on_ice: Scenario) -> None:
    assert _largest_side_slip_deg(burst_on_ice, grip=True) < 5.0


def test_without_the_grip_the_same_burst_spins_the_car(burst_on_ice: Scenario) -> None:
    # the path controller alone steers past the front's grip and keeps the throttle
    # in the slide: the car swings wider each time and spins (seen at 180 deg)
    assert _largest_side_slip_deg(burst_on_ice, grip=False) > 60.0
