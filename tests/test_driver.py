"""Driver: speed profile, pedal mapping, events, and closed-loop following on a
kinematic bicycle with a point-mass longitudinal model written here (no PyBullet)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import compiled as kernels
import vehiclesim.physics.driver as driver_mod
import vehiclesim.physics.driver_events as events_mod
import vehiclesim.physics.driver_kernels as kernels_mod
import vehiclesim.physics.driver_laws as laws_mod
import vehiclesim.physics.speed_profile as profile_mod
from vehiclesim.physics.driver import Driver, PathCurve
from vehiclesim.physics.driver_events import (
    EventSchedule,
    gust_force,
    pedal_override,
    pulse_shape,
)
from vehiclesim.physics.driver_laws import (
    SpeedGains,
    SteerGains,
    pedals_from_accel,
    rate_limit,
    speed_control,
    steer_feedforward,
)
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.speed_profile import (
    SpeedProfile,
    profile_distance,
    speed_target,
    speed_target_accel,
)
from vehiclesim.scenario import parse_scenario
from vehiclesim.truth.types import ChassisState, WheelState

G = 9.80665

# -- speed profile --------------------------------------------------------------------


PROFILE = SpeedProfile(t_s=(0.0, 10.0, 30.0, 40.0), v_mps=(0.0, 10.0, 10.0, 4.0))


@pytest.mark.parametrize(
    ("t", "v", "a"),
    [
        (-5.0, 0.0, 0.0),  # before the first knot: its speed, no slope
        (0.0, 0.0, 1.0),
        (2.5, 2.5, 1.0),
        (10.0, 10.0, 0.0),  # at a knot: the slope of the piece that starts there
        (20.0, 10.0, 0.0),
        (35.0, 7.0, -0.6),
        (40.0, 4.0, 0.0),
        (100.0, 4.0, 0.0),
    ],
)
def test_speed_target_interpolates_and_holds_the_ends(t: float, v: float, a: float) -> None:
    assert speed_target(PROFILE, t) == pytest.approx(v, abs=1e-12)
    assert speed_target_accel(PROFILE, t) == pytest.approx(a, abs=1e-12)


def test_speed_target_vectorised_matches_scalar() -> None:
    t = np.linspace(-3.0, 45.0, 97)
    vec = speed_target(PROFILE, t)
    assert vec.shape == t.shape
    np.testing.assert_allclose(vec, [speed_target(PROFILE, float(x)) for x in t], atol=1e-12)


def test_profile_distance_is_the_integral_of_the_profile() -> None:
    # Trajectory 1: 0.5 a t^2 in the first 60 s, then 450 + 15 (t - 60).
    p = SpeedProfile(t_s=(0.0, 60.0, 600.0), v_mps=(0.0, 15.0, 15.0))
    assert profile_distance(p, 30.0) == pytest.approx(0.5 * 0.25 * 30.0**2)
    assert profile_distance(p, 120.0) == pytest.approx(450.0 + 15.0 * 60.0)
    assert profile_distance(p, 700.0) == pytest.approx(450.0 + 15.0 * 640.0)
    t = np.linspace(0.0, 40.0, 4001)
    v = speed_target(PROFILE, t)
    trapezoid = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    np.testing.assert_allclose(profile_distance(PROFILE, t), trapezoid, atol=1e-9)


def test_path_curve_matches_the_route_path() -> None:
    sc = _scenario(
        [
            {"length_m": 50.0},
            {"length_m": 80.0, "turn_deg": 120.0},
            {"length_m": 30.0},
            {"length_m": 60.0, "turn_deg": -200.0},
            {"length_m": 40.0},
        ],
        [(0.0, 1.0), (1.0, 1.0)],
        origin={"heading_deg": 300.0},
    )
    route = RoutePath.from_scenario(sc.route, sc.origin.heading_deg)
    curve = PathCurve.from_route(sc.route, float(route.yaw(0.0)))
    s = np.linspace(-20.0, route.length_m + 20.0, 2001)
    # 1e-12: the same formula in scalar form; only rounding differs.
    np.testing.assert_allclose([curve.yaw(float(x)) for x in s], route.yaw(s), atol=1e-12)
    np.testing.assert_allclose(
        [curve.curvature(float(x)) for x in s], route.curvature(s), atol=1e-12
    )


# -- pedals ---------------------------------------------------------------------------


def test_pedals_are_exclusive_continuous_and_bounded() -> None:
    g = SpeedGains()
    a = np.linspace(-15.0, 10.0, 5001)
    pedals = np.array([pedals_from_accel(float(x), g) for x in a])
    assert np.all(pedals >= 0.0) and np.all(pedals <= 1.0)
    assert np.all(pedals[:, 0] * pedals[:, 1] == 0.0)
    # Continuity: a 5 mm/s^2 step in demand moves a pedal by at most step / authority.
    max_jump = np.max(np.abs(np.diff(pedals, axis=0)))
    assert (
        max_jump <= (a[1] - a[0]) / min(g.accel_full_throttle_mps2, g.decel_full_brake_mps2) + 1e-12
    )
    # The coast band: small negative demands use neither pedal.
    assert pedals_from_accel(-0.5 * g.coast_band_mps2, g) == (0.0, 0.0)


def test_brake_is_held_at_standstill_with_zero_target() -> None:
    g = SpeedGains()
    throttle, brake, integ = speed_control(0.0, 0.0, 0.05, 3.0, 0.01, g)
    assert throttle == 0.0
    assert brake == g.hold_brake
    assert integ == 0.0


def test_integrator_is_frozen_while_the_pedal_is_saturated() -> None:
    g = SpeedGains()
    # A huge speed error saturates the demand: the integral must not grow, and the
    # throttle gives the demand limit, not more.
    _, _, integ = speed_control(30.0, 0.0, 0.0 + 1.0, 0.0, 0.01, g)
    throttle, _, integ2 = speed_control(30.0, 0.0, 1.0, integ, 0.01, g)
    assert throttle == pytest.approx(g.max_accel_mps2 / g.accel_full_throttle_mps2)
    assert integ2 == integ == 0.0
    # With a demand limit above the pedal's authority the pedal saturates instead.
    g_hard = SpeedGains(max_accel_mps2=100.0)
    throttle, _, integ3 = speed_control(30.0, 0.0, 1.0, 0.0, 0.01, g_hard)
    assert throttle == 1.0
    assert integ3 == 0.0
    # A small error integrates, and the integral is clamped.
    integ = 0.0
    for _ in range(100000):
        _, _, integ = speed_control(10.0, 0.0, 9.9, integ, 0.01, g)
    assert integ * g.ki == pytest.approx(g.integ_limit_mps2)


def test_rate_limit_and_pulse_shape() -> None:
    assert rate_limit(0.0, 1.0, 0.5, 0.1) == pytest.approx(0.05)
    assert rate_limit(0.0, -1.0, 0.5, 0.1) == pytest.approx(-0.05)
    assert rate_limit(0.0, 0.01, 0.5, 0.1) == 0.01
    t = np.linspace(-1.0, 3.0, 4001)
    p = np.array([pulse_shape(float(x), 0.0, 2.0, 0.3) for x in t])
    assert np.all(p[(t <= 0.0) | (t >= 2.0)] == 0.0)
    assert np.all(p[(t >= 0.3) & (t <= 1.7)] == 1.0)
    # Smooth edges: the largest step between samples 1 ms apart stays near the
    # raised cosine's peak slope pi / (2 * edge) per second.
    assert np.max(np.abs(np.diff(p))) <= math.pi / (2 * 0.3) * 1e-3 * 1.01
    assert pulse_shape(0.15, 0.0, 2.0, 0.3) == pytest.approx(0.5)


def test_feedforward_is_ackermann_plus_understeer() -> None:
    g = SteerGains(wheelbase_m=2.7, understeer_rad_per_mps2=0.004)
    kappa = 1.0 / 50.0
    assert steer_feedforward(kappa, 0.0, g) == pytest.approx(math.atan(2.7 / 50.0))
    assert steer_feedforward(kappa, 10.0, g) - steer_feedforward(kappa, 0.0, g) == pytest.approx(
        0.004 * 100.0 / 50.0
    )


def _chassis(yaw: float, v: float = 0.0) -> ChassisState:
    """A level chassis at the origin with yaw psi (rad, CCW from north)."""
    c, s = math.cos(yaw), math.sin(yaw)
    C_m_w = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    z4 = np.zeros(4)
    wheels = WheelState(z4, z4, np.ones(4, dtype=bool), z4, z4, z4)
    return ChassisState(0.0, np.zeros(3), v * C_m_w[:, 1], C_m_w, np.zeros(3), wheels)


# -- closed loop on a kinematic bicycle -----------------------------------------------

L_WB = 2.7


def _scenario(segments: list[dict], profile: list[tuple[float, float]], events=(), **extra):
    return parse_scenario(
        {
            "name": "kinematic",
            "duration_s": profile[-1][0],
            "route": {"segments": segments, "transition_m": 20.0},
            "speed_profile": [{"t_s": t, "speed_mps": v} for t, v in profile],
            "events": list(events),
            **extra,
        }
    )


def _simulate(
    scenario,
    dt: float = 0.005,
    start_offset_m: float = 0.0,
    start_heading_err_rad: float = 0.0,
    grade: float = 0.03,
):
    """Kinematic bicycle (rear-axle reference, first-order steering lag) and a point-mass
    longitudinal model whose resistance differs from the driver's feedforward (grade,
    +30 % rolling, +20 % aero, 0.15 s pedal lag): the PI feedback must absorb that."""
    route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
    sg = SpeedGains()
    tg = SteerGains(wheelbase_m=L_WB)
    driver = Driver.from_scenario(scenario, route, speed_gains=sg, steer_gains=tg)
    yaw0 = float(route.yaw(0.0))
    # Left of the direction of travel (-sin, cos) is (-cos, -sin).
    x, y = route.point(0.0) + start_offset_m * np.array((-math.cos(yaw0), -math.sin(yaw0)))
    yaw = yaw0 + start_heading_err_rad
    v, delta, accel = 0.0, 0.0, 0.0
    rows = []
    n = round(scenario.duration_s / dt)
    for k in range(n + 1):
        t = k * dt
        out = driver.step(t, x, y, yaw, v, v * math.tan(delta) / L_WB)
        rows.append(
            (
                t,
                v,
                out.v_target,
                out.lateral_m,
                out.throttle,
                out.brake,
                out.steer_rad,
                out.s_m,
                out.steer_pulse_rad,
                out.heading_err_rad,
            )
        )
        # Plant.
        delta += (out.steer_rad - delta) * dt / 0.05
        a_pedal = out.throttle * sg.accel_full_throttle_mps2 - (
            out.brake * sg.decel_full_brake_mps2 if v > 0.0 else 0.0
        )
        resist = 1.3 * sg.rolling_mps2 * min(v / 0.5, 1.0) + 1.2 * sg.aero_per_m * v * v
        accel += (a_pedal - resist - G * grade - accel) * dt / 0.15
        v_new = v + accel * dt
        if v_new < 0.0 and out.brake > 0.0:
            v_new, accel = 0.0, 0.0  # brakes hold the car, they do not reverse it
        v_mid = 0.5 * (v + v_new)
        yaw_mid = yaw + 0.5 * v_mid * math.tan(delta) / L_WB * dt
        x += -math.sin(yaw_mid) * v_mid * dt
        y += math.cos(yaw_mid) * v_mid * dt
        yaw += v_mid * math.tan(delta) / L_WB * dt
        v = v_new
    return np.array(rows), driver


TURN = [{"length_m": 80.0}, {"length_m": 120.0, "turn_deg": 90.0}, {"length_m": 600.0}]
PROFILE_POINTS = [
    (0.0, 0.0),
    (10.0, 10.0),
    (35.0, 10.0),
    (45.0, 5.0),
    (55.0, 5.0),
    (60.0, 0.0),
    (70.0, 0.0),
]


@pytest.fixture(scope="module")
def turn_run():
    sc = _scenario(TURN, PROFILE_POINTS, origin={"heading_deg": 45.0})
    return _simulate(sc)


def test_closed_loop_follows_a_90_degree_turn(turn_run) -> None:
    rows, driver = turn_run
    t, v, lat, s = rows[:, 0], rows[:, 1], rows[:, 3], rows[:, 7]
    # The 90-degree arc (radius 76 m at 10 m/s) lies inside the run.
    assert s.max() > 80.0 + 120.0 + 20.0
    moving = v > 0.5
    # 0.3 m: the brief's tracking requirement for the turn.
    assert np.max(np.abs(lat[moving])) < 0.3
    # Heading at the end: the car drives along the last straight (yaw +90 deg).
    assert driver.last.heading_err_rad == pytest.approx(0.0, abs=math.radians(1.0))
    assert t[-1] == pytest.approx(70.0)


def test_closed_loop_tracks_the_speed_profile(turn_run) -> None:
    rows, _ = turn_run
    t, v, v_t, throttle, brake = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 4], rows[:, 5]
    # After transients: 3 s after the start and after each change of slope (the plant's
    # 0.15 s pedal lag and the unmodelled 3 % grade must be absorbed by then).
    knots = np.array([p[0] for p in PROFILE_POINTS])
    settled = (t > 3.0) & np.all(np.abs(t[:, None] - knots[None, 1:]) > 3.0, axis=1)
    # 0.2 m/s: the brief's speed-tracking requirement.
    assert np.max(np.abs(v - v_t)[settled]) < 0.2
    assert np.all(throttle * brake == 0.0)
    # Stopped at the end with the brake held.
    assert v[-1] < 0.05
    assert brake[-1] == SpeedGains().hold_brake


def test_closed_loop_recovers_from_an_initial_offset() -> None:
    sc = _scenario([{"length_m": 600.0}], [(0.0, 10.0), (40.0, 10.0)])
    rows, _ = _simulate(sc, start_offset_m=2.0, grade=0.0)
    t, lat = rows[:, 0], rows[:, 3]
    assert lat[0] == pytest.approx(2.0, abs=1e-6)  # + left: the start was to the left
    # Well damped (zeta 0.9, overshoot of the linear model < 1 %): allow 10 % of the start
    # offset for the steering lag and rate limit; inside 5 cm after 6 look-ahead times
    # (look-ahead 10 m at 10 m/s: 1 s).
    assert np.min(lat) > -0.2
    assert np.max(np.abs(lat[t > 6.0])) < 0.05
    # A heading error alone (car pointing 5 deg to the right of the route) is removed too.
    rows, _ = _simulate(sc, start_heading_err_rad=math.radians(-5.0), grade=0.0)
    t, lat, heading_err = rows[:, 0], rows[:, 3], rows[:, 9]
    assert np.min(lat) < -0.1  # it first drifts right, as it points right
    assert np.max(np.abs(lat[t > 12.0])) < 0.05
    assert np.max(np.abs(heading_err[t > 12.0])) < math.radians(0.2)


def test_events_apply_in_their_windows_only() -> None:
    events = [
        {"t_s": 20.0, "duration_s": 2.0, "kind": "throttle", "magnitude": 0.9},
        {"t_s": 26.0, "duration_s": 1.5, "kind": "brake", "magnitude": 0.7},
        {"t_s": 30.0, "duration_s": 1.5, "kind": "steer", "magnitude": 3.0},
        {"t_s": 33.0, "duration_s": 1.5, "kind": "gust", "magnitude": 2500.0},
    ]
    sc = _scenario([{"length_m": 800.0}], [(0.0, 0.0), (10.0, 10.0), (40.0, 10.0)], events)
    rows, driver = _simulate(sc, grade=0.0)
    t, throttle, brake, steer = rows[:, 0], rows[:, 4], rows[:, 5], rows[:, 6]
    in_thr = (t >= 20.0) & (t < 22.0)
    in_brk = (t >= 26.0) & (t < 27.5)
    assert np.all(throttle[in_thr] == 0.9) and np.all(brake[in_thr] == 0.0)
    assert np.all(brake[in_brk] == 0.7) and np.all(throttle[in_brk] == 0.0)
    sched = driver.schedule
    for tk in t:
        forced = pedal_override(sched, float(tk))
        assert (forced is not None) == bool((20.0 <= tk < 22.0) or (26.0 <= tk < 27.5))
    # Before the first and between the events the controller's own gentle pedal is back.
    assert np.all(throttle[(t > 12.0) & (t < 20.0)] < 0.3)
    assert np.all(throttle[(t > 24.0) & (t < 26.0)] < 0.3)
    # The steering pulse: the scripted 3 deg with raised-cosine edges inside its window,
    # nothing outside; the controller then counter-steers the yaw it causes.
    pulse = rows[:, 8]
    expected = np.array([math.radians(3.0) * pulse_shape(float(x), 30.0, 1.5, 0.3) for x in t])
    np.testing.assert_allclose(pulse, expected, atol=1e-12)
    assert np.all(pulse[(t <= 30.0) | (t >= 31.5)] == 0.0)
    assert np.max(pulse) == pytest.approx(math.radians(3.0))
    assert np.max(np.abs(steer[(t > 12.0) & (t < 29.9)])) < math.radians(0.5)
    assert np.max(steer[(t > 30.3) & (t < 31.2)]) > math.radians(1.5)

    heading_north = _chassis(0.0)  # forward = +y (north), right = +x (east)
    assert np.allclose(driver.chassis_force_w(33.75, heading_north), (2500.0, 0.0, 0.0))
    facing_west = _chassis(math.pi / 2)  # forward = -x, right = +y (north)
    assert np.allclose(driver.chassis_force_w(33.75, facing_west), (0.0, 2500.0, 0.0))
    for tq in (32.9, 33.0, 34.5, 36.0, 10.0):
        assert np.all(driver.chassis_force_w(tq, heading_north) == 0.0)
    edge = driver.chassis_force_w(33.15, heading_north)[0]
    assert 0.0 < edge < 2500.0


def test_from_scenario_holds_the_brake_while_settling_and_returns_commands() -> None:
    from vehiclesim.physics.vehicle import Commands, VehicleParams
    from vehiclesim.scenario import load_scenario

    sc = load_scenario("smoke")
    route = RoutePath.from_scenario(sc.route, sc.origin.heading_deg)
    driver = Driver.from_scenario(sc, route, VehicleParams())
    assert driver.default_dt == pytest.approx(1.0 / sc.physics.rate_hz)
    cmd = driver.commands(-1.0, _chassis(float(route.yaw(0.0))))
    assert isinstance(cmd, Commands)
    assert cmd.throttle == 0.0 and cmd.brake == driver.speed_gains.hold_brake
    # Just after t = 0 the profile asks to move off: brake released, throttle applied.
    cmd = driver.commands(0.01, _chassis(float(route.yaw(0.0))))
    assert cmd.brake == 0.0 and cmd.throttle > 0.0
    assert cmd.steer == pytest.approx(0.0, abs=1e-9)


# -- real physics ---------------------------------------------------------------------


def test_smoke_scenario_on_pybullet_follows_profile_and_route() -> None:
    """16 s of the smoke scenario on the real PyBullet car (acceleration to 10 m/s, then
    a 3 % grade): the same requirements as on the kinematic model."""
    from vehiclesim.physics.simulation import PhysicsSim
    from vehiclesim.scenario import load_scenario

    sc = load_scenario("smoke")
    sim = PhysicsSim(sc)
    sim.settle()
    rows = []
    for _ in range(16 * sc.physics.rate_hz):
        st = sim.step()
        o = sim.driver.last
        rows.append((st.t, o.v_forward, o.v_target, o.lateral_m, o.throttle, o.brake))
    sim.close()
    t, v, v_t, lat, throttle, brake = np.array(rows).T
    assert t[-1] == pytest.approx(16.0)
    # 0.2 m/s: the brief's speed-tracking requirement, from 1 s after the start.
    assert np.max(np.abs(v - v_t)[t > 1.0]) < 0.2
    # 0.1 m: the 0.3 m requirement minus margin for roughness; the route is straight here.
    assert np.max(np.abs(lat)) < 0.1
    assert np.all(throttle * brake == 0.0)
    assert np.all(brake[t > 0.5] == 0.0)


def test_traction_control_fades_the_throttle_with_drive_slip() -> None:
    sc = _scenario([{"length_m": 500.0}], [(0.0, 0.0), (10.0, 10.0), (20.0, 10.0)])
    route = RoutePath.from_scenario(sc.route, 0.0)
    g = SpeedGains()
    throttles = []
    for slip in (
        0.0,
        g.tc_slip_start,
        g.tc_slip_start + 0.5 * g.tc_slip_band,
        g.tc_slip_start + g.tc_slip_band,
        1.0,
    ):
        d = Driver.from_scenario(sc, route, speed_gains=g, steer_gains=SteerGains())
        throttles.append(d.step(5.0, 0.0, 12.5, 0.0, 5.0, 0.0, slip).throttle)
    full = throttles[0]
    assert full > 0.0
    np.testing.assert_allclose(throttles, [full, full, 0.5 * full, 0.0, 0.0], atol=1e-12)


# -- the compiled kernels -------------------------------------------------------------

needs_numba = pytest.mark.skipif(
    not kernels.ENABLED, reason="kernels not compiled (ALIGN_NUMBA=0 or no numba)"
)


def _python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Swap every compiled kernel the driver and its control laws call (their own and
    those they import) for its Python source: the driver then runs interpreted."""
    for module in (driver_mod, kernels_mod, laws_mod):
        for name, obj in list(vars(module).items()):
            if hasattr(obj, "py_func"):
                monkeypatch.setattr(module, name, obj.py_func)
    assert not hasattr(driver_mod.driver_commands, "py_func")
    assert not hasattr(kernels_mod.driver_step, "py_func")
    assert not hasattr(laws_mod._speed_control, "py_func")


@needs_numba
def test_compiled_control_laws_match_their_python_source() -> None:
    rng = np.random.default_rng(7)
    sg = SpeedGains().record[0]
    tg = SteerGains(understeer_rad_per_mps2=0.002).record[0]
    events = EventSchedule(
        throttle=((1.0, 2.0, 0.7),),
        brake=((2.5, 1.0, 0.4),),
        steer=((1.5, 1.0, 0.05), (2.0, 0.8, -0.02)),
        gust=((0.5, 3.0, 900.0),),
    ).tables
    cases = [
        (
            laws_mod._speed_control,
            lambda: (
                rng.uniform(-1, 20),
                rng.uniform(-2, 2),
                rng.uniform(-1, 20),
                rng.uniform(-5, 5),
                rng.uniform(0, 0.01),
                sg,
            ),
        ),
        (laws_mod._pedals_from_accel, lambda: (rng.uniform(-12, 8), sg, rng.uniform(-5, 40))),
        (laws_mod._steer_feedforward, lambda: (rng.uniform(-0.05, 0.05), rng.uniform(0, 30), tg)),
        (
            laws_mod._steer_feedback,
            lambda: (rng.uniform(-3, 3), rng.uniform(-0.5, 0.5), rng.uniform(-2, 30), tg),
        ),
        (profile_mod.profile_at, lambda: (PROFILE.array, rng.uniform(-5, 45))),
        (events_mod.pedal_override_at, lambda: (events[0], events[1], rng.uniform(0, 4))),
        (events_mod.pulse_sum, lambda: (events[int(rng.integers(0, 4))], rng.uniform(0, 4), 0.3)),
        (pulse_shape, lambda: (rng.uniform(-1, 3), 0.0, 2.0, rng.uniform(0, 1.5))),
        (laws_mod.wrap_angle, lambda: (rng.uniform(-20, 20),)),
        (rate_limit, lambda: (rng.uniform(-1, 1), rng.uniform(-1, 1), 0.5, rng.uniform(0, 0.1))),
    ]
    for kernel, draw in cases:
        for _ in range(300):
            args = draw()
            compiled = np.atleast_1d(np.asarray(kernel(*args), dtype=float))
            python = np.atleast_1d(np.asarray(kernel.py_func(*args), dtype=float))
            # 1e-12: the same source, compiled without fast-math; only libm may differ.
            np.testing.assert_allclose(
                compiled, python, rtol=1e-12, atol=1e-12, err_msg=kernel.__name__
            )


@needs_numba
def test_compiled_driver_matches_its_python_source_on_the_kinematic_car(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    events = [
        {"t_s": 12.0, "duration_s": 1.0, "kind": "throttle", "magnitude": 0.6},
        {"t_s": 15.0, "duration_s": 1.0, "kind": "brake", "magnitude": 0.5},
        {"t_s": 17.0, "duration_s": 1.5, "kind": "steer", "magnitude": -2.0},
    ]
    sc = _scenario(
        TURN,
        [(0.0, 0.0), (8.0, 10.0), (25.0, 10.0), (30.0, 0.0), (32.0, 0.0)],
        events,
        origin={"heading_deg": 45.0},
    )
    compiled, _ = _simulate(sc, start_offset_m=0.3)
    _python_path(monkeypatch)
    python, _ = _simulate(sc, start_offset_m=0.3)
    # Every output of every step; 1e-12: the same source (the loop would amplify a
    # wrong branch or formula far beyond that).
    np.testing.assert_allclose(compiled, python, rtol=1e-12, atol=1e-12)


def test_projection_fallback_when_newton_from_the_previous_s_fails() -> None:
    # A point at the centre of the 90-degree turn has no unique foot point: Newton from
    # the previous s gives up and the driver takes the route's global search.
    sc = _scenario(TURN, [(0.0, 5.0), (10.0, 5.0)])
    route = RoutePath.from_scenario(sc.route, 0.0)
    driver = Driver.from_scenario(sc, route, speed_gains=SpeedGains(), steer_gains=SteerGains())
    s_mid = 80.0 + 60.0
    radius = 120.0 / (math.pi / 2)
    x, y = route.point(s_mid) + radius * np.array(
        (-math.cos(route.yaw(s_mid)), -math.sin(route.yaw(s_mid)))
    )
    assert route.project_xy(float(x), float(y), 0.0) is None
    out = driver.step(1.0, float(x), float(y), 0.0, 5.0)
    s, lat = route.project(np.array((x, y)))
    assert (out.s_m, out.lateral_m) == (s, lat)
    assert driver.state.s_m == s
    # The next step starts Newton from there again.
    out = driver.step(1.01, 0.0, 10.0, 0.0, 5.0)
    assert out.s_m == pytest.approx(10.0, abs=1e-9)


def test_gust_force_of_the_stepped_time_equals_the_fresh_one() -> None:
    sc = _scenario(
        [{"length_m": 400.0}],
        [(0.0, 10.0), (10.0, 10.0)],
        [{"t_s": 2.0, "duration_s": 1.0, "kind": "gust", "magnitude": -1200.0}],
    )
    route = RoutePath.from_scenario(sc.route, 0.0)
    driver = Driver.from_scenario(sc, route)
    chassis = _chassis(0.0, 10.0)
    for t in np.arange(1.5, 3.5, 0.05):
        expected = gust_force(driver.schedule, float(t)) * np.array((1.0, 0.0, 0.0))
        fresh = driver.chassis_force_w(float(t), chassis)  # not the stepped time
        driver.commands(float(t), chassis)
        stepped = driver.chassis_force_w(float(t), chassis)
        assert np.array_equal(fresh, expected) and np.array_equal(stepped, expected)
    assert gust_force(driver.schedule, 2.5) == -1200.0


@pytest.mark.slow
@needs_numba
def test_compiled_driver_matches_its_python_source_on_pybullet(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """26 s of the smoke scenario with every event kind on the real car: the compiled
    and the interpreted driver command the same and leave the car in the same state."""
    from vehiclesim.physics.simulation import PhysicsSim
    from vehiclesim.scenario import load_scenario

    doc = load_scenario("smoke").model_dump()
    doc["events"] = [
        {"t_s": 11.0, "duration_s": 1.0, "kind": "throttle", "magnitude": 0.6},
        {"t_s": 14.0, "duration_s": 1.0, "kind": "brake", "magnitude": 0.5},
        {"t_s": 18.0, "duration_s": 1.5, "kind": "steer", "magnitude": 2.0},
        {"t_s": 22.0, "duration_s": 1.5, "kind": "gust", "magnitude": 1500.0},
    ]
    sc = parse_scenario(doc)

    def run() -> tuple[np.ndarray, np.ndarray]:
        """Per step: t, throttle, brake, steer, |gust| (N), the applied wrench (6); and
        the final state."""
        sim = PhysicsSim(sc)
        sim.settle()
        rows = []
        for _ in range(26 * sc.physics.rate_hz):
            t = sim.t
            gust = np.linalg.norm(sim.driver.chassis_force_w(t, sim.state))
            st = sim.step()
            c = sim.last_cmd
            rows.append((t, c.throttle, c.brake, c.steer, gust, *sim.last_wrench_w))
        sim.close()
        return np.array(rows), np.concatenate((st.p_w, st.v_w, st.C_m_w.ravel(), st.omega_wm_m))

    rows_c, final_c = run()
    _python_path(monkeypatch)
    rows_p, final_p = run()
    # 1e-12 on the commands, 1e-9 relative on the forces and the final state: the same
    # source; contact physics would amplify any difference in a command far beyond these.
    np.testing.assert_allclose(rows_c[:, :5], rows_p[:, :5], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rows_c[:, 5:], rows_p[:, 5:], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(final_c, final_p, rtol=1e-9, atol=1e-9)
    # Every event kind acted: pedals forced, the steer pulse and the gust applied.
    t, throttle, brake, steer, gust = rows_c[:, :5].T
    assert np.all(throttle[(t >= 11.0) & (t < 12.0)] == 0.6)
    assert np.all(brake[(t >= 14.0) & (t < 15.0)] == 0.5)
    assert np.max(steer[(t > 18.3) & (t < 19.2)]) > math.radians(1.5)
    assert np.max(gust) == pytest.approx(1500.0)
    assert np.all(gust[(t <= 22.0) | (t >= 23.5)] == 0.0)
