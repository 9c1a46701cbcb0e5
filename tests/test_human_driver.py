"""The human driver and the crosswind: on a kinematic bicycle written here (no PyBullet)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehiclesim.physics.driver import Driver
from vehiclesim.physics.human_driver import PRESETS, HumanDriver, human_params
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.wind import CrosswindTurbulence
from vehiclesim.scenario import Wind, parse_scenario
from vehiclesim.truth.types import ChassisState, WheelState

L_WB = 2.7
DT = 0.005
_Z = np.zeros(4)
WHEELS = WheelState(_Z, _Z, np.ones(4, bool), _Z, _Z, _Z)


def _scenario(**extra):  # type: ignore[no-untyped-def]
    return parse_scenario(
        {
            "name": "straight",
            "duration_s": 120.0,
            "physics": {"rate_hz": 200},  # the plant's step, DT
            "route": {"segments": [{"length_m": 5000.0}]},
            "speed_profile": [
                {"t_s": 0.0, "speed_mps": 25.0},
                {"t_s": 120.0, "speed_mps": 25.0},
            ],
            **extra,
        }
    )


def _state(t: float, x: float, y: float, yaw: float, v: float, r: float) -> ChassisState:
    c, s = math.cos(yaw), math.sin(yaw)
    C = np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))  # Rz(yaw), yaw CCW from north
    return ChassisState(
        t, np.array((x, y, 0.0)), C @ np.array((0.0, v, 0.0)), C, np.array((0, 0, r)), WHEELS
    )


def _drive(sc, seconds: float, jump: tuple[float, float] | None = None):  # type: ignore[no-untyped-def]
    """Kinematic bicycle at the commanded speed's first-order response; ``jump`` (t, m)
    moves the car sideways (left) at t. Rows: t, lateral, steer, throttle, v."""
    route = RoutePath.from_scenario(sc.route, 0.0)
    driver = Driver.from_scenario(sc, route)
    x, y, yaw, v, delta = 0.0, 0.0, 0.0, 25.0, 0.0
    rows = []
    for k in range(round(seconds / DT)):
        t = k * DT
        if jump is not None and abs(t - jump[0]) < DT / 2:
            x -= jump[1]  # left of north is west
        r = v * math.tan(delta) / L_WB
        cmd = driver.commands(t, _state(t, x, y, yaw, v, r))
        rows.append((t, driver.last.lateral_m, cmd.steer, cmd.throttle, v))
        delta += (cmd.steer - delta) * DT / 0.05
        v += (cmd.throttle * 5.0 - cmd.brake * 8.0 - 0.12 - 2.5e-4 * v * v) * DT
        x += -math.sin(yaw) * v * DT
        y += math.cos(yaw) * v * DT
        yaw += v * math.tan(delta) / L_WB * DT
    return driver, np.array(rows)


def test_the_default_is_the_ideal_driver_itself() -> None:
    sc = _scenario()
    driver = Driver.from_scenario(sc, RoutePath.from_scenario(sc.route, 0.0))
    assert type(driver) is Driver
    human = Driver.from_scenario(
        _scenario(driver={"model": "human"}), RoutePath.from_scenario(sc.route, 0.0)
    )
    assert isinstance(human, HumanDriver)


def test_fields_replace_the_presets_values() -> None:
    p = human_params(_scenario(driver={"model": "human", "steer_noise_deg": 0.5}).driver)
    assert p.steer_noise_rad == pytest.approx(math.radians(0.5))
    assert p.wander_m == PRESETS["calm"].wander_m


def test_same_seed_same_drive_other_seed_other_drive() -> None:
    a = _drive(_scenario(driver={"model": "human"}), 5.0)[1]
    b = _drive(_scenario(driver={"model": "human"}), 5.0)[1]
    c = _drive(_scenario(driver={"model": "human", "seed": 9}), 5.0)[1]
    assert np.array_equal(a, b)
    assert not np.allclose(a[:, 2], c[:, 2])


QUIET = {
    "model": "human",
    "steer_noise_deg": 0.0,
    "wander_m": 0.0,
    "speed_noise_mps": 0.0,
    "pedal_noise": 0.0,
}


def test_the_person_reacts_after_the_reaction_time() -> None:
    """A sideways jump of 0.5 m at 5 s: the steering is the same as without it until the
    reaction time has passed, then it differs."""
    sc = _scenario(driver={**QUIET, "reaction_time_s": 0.3})
    _, calm = _drive(sc, 7.0)
    _, jumped = _drive(sc, 7.0, jump=(5.0, 0.5))
    t = calm[:, 0]
    differs = np.abs(calm[:, 2] - jumped[:, 2]) > 1e-12
    first = t[np.argmax(differs)]
    assert first == pytest.approx(5.0 + 0.3, abs=1.5 * DT)
    # the ideal driver reacts in the same step
    _, ideal = _drive(_scenario(), 7.0, jump=(5.0, 0.5))
    _, ideal0 = _drive(_scenario(), 7.0)
    first_ideal = t[np.argmax(np.abs(ideal[:, 2] - ideal0[:, 2]) > 1e-12)]
    assert first_ideal == pytest.approx(5.0, abs=1.5 * DT)


@pytest.fixture(scope="module")
def straight_runs():  # type: ignore[no-untyped-def]
    return {
        name: _drive(_scenario(driver={"model": "human", "preset": name}), 120.0)[1]
        for name in ("calm", "nervous")
    } | {"ideal": _drive(_scenario(), 120.0)[1]}


def test_people_wander_in_their_lane_and_the_nervous_one_steers_more(straight_runs) -> None:  # type: ignore[no-untyped-def]
    settled = {k: r[r[:, 0] > 20.0] for k, r in straight_runs.items()}
    sdlp = {k: float(np.std(r[:, 1])) for k, r in settled.items()}
    steer = {k: float(np.std(r[:, 2])) for k, r in settled.items()}
    # the ideal controller on a kinematic car holds the line to rounding
    assert sdlp["ideal"] < 1e-3
    # a person weaves by tenths of a metre (sober drivers on the road: about 0.2 m) and
    # stays in a 3.5 m lane
    assert 0.05 < sdlp["calm"] < 0.5
    for r in settled.values():
        assert np.max(np.abs(r[:, 1])) < 1.75 - 0.9  # half a lane less half a car
    assert steer["nervous"] > 1.5 * steer["calm"] > 0.0
    # speed keeping: the misjudged speed and the pedal noise move it by tenths of m/s
    v_std = {k: float(np.std(r[:, 4])) for k, r in settled.items()}
    assert 0.05 < v_std["calm"] < 1.0
    assert v_std["ideal"] < 0.01


class _Moving:
    """A car heading north at 20 m/s."""

    C_m_w = np.eye(3)
    v_w = np.array((0.0, 20.0, 0.0))


def test_dryden_turbulence_has_its_sigma() -> None:
    cfg = Wind(turbulence_sigma_mps=1.5)
    wind = CrosswindTurbulence(cfg, np.random.default_rng(4), 0.01)
    car = _Moving()
    w = []
    for k in range(200_000):  # 2000 s: ~1700 correlation times L / V = 1.15 s
        wind.force_w(k * 0.01, car)  # type: ignore[arg-type]
        w.append(wind.lateral_wind)
    w = np.array(w[1000:])
    # the shaping filter's variance is sigma^2 (module docstring); 1700 independent
    # stretches give a 2-3 % sampling error on the std, Euler at dt/T = 0.01 about 1 %
    assert np.std(w) == pytest.approx(1.5, rel=0.06)
    # Dryden's lateral autocorrelation exp(-x/L) (1 - x / (2 L)): 0.5 / e at x = L
    T = round(23.0 / 20.0 / 0.01)
    rho = np.corrcoef(w[:-T], w[T:])[0, 1]
    assert rho == pytest.approx(0.5 / math.e, abs=0.04)


def test_a_west_wind_pushes_a_north_bound_car_east() -> None:
    cfg = Wind(mean_speed_mps=10.0, from_deg=270.0)
    f = CrosswindTurbulence(cfg, np.random.default_rng(0), 0.01).force_w(0.0, _Moving())  # type: ignore[arg-type]
    # 0.5 rho A C_y_beta V_air w = 0.5 * 1.2 * 2.2 * 2.5 * 20 * 10
    assert f == pytest.approx((660.0, 0.0, 0.0))


def test_each_run_seed_drives_its_own_person_unless_the_scenario_fixes_one() -> None:
    """A campaign trial's seed draws the person and the wind (physically different
    drives); ``driver.seed`` in the scenario pins the person for every trial."""
    sc = _scenario(driver={"model": "human"})
    route = RoutePath.from_scenario(sc.route, 0.0)

    def first_draws(scenario, seed: int) -> np.ndarray:
        d = Driver.from_scenario(scenario, route, seed=seed)
        return d._rng.standard_normal(4)  # type: ignore[attr-defined]

    assert not np.array_equal(first_draws(sc, 1), first_draws(sc, 2))
    np.testing.assert_array_equal(first_draws(sc, 1), first_draws(sc, 1))
    pinned = _scenario(driver={"model": "human", "seed": 7})
    np.testing.assert_array_equal(first_draws(pinned, 1), first_draws(pinned, 2))
