"""What the PyBullet car must keep doing, qualitatively (real PyBullet, ~10 s in all).

Traction slip of a few percent, side slip in a steady turn, wheel spin on ice under
full throttle, wheel lock under full brake with a locked-wheel deceleration near mu g.
The numbers behind these bounds: scripts/characterize_physics.py. The pedals are held
open-loop (the scenario Driver only steers), so the checks do not depend on the speed
controller's tuning.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.physics.vehicle import Commands, VehicleParams, static_loads
from vehiclesim.scenario import Scenario, parse_scenario
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.types import ChassisState

G = 9.80665
PARAMS = VehicleParams()
MU_ICE = 0.1

Pedals = Callable[[float, float], "tuple[float, float] | None"]


class PedalOverride:
    """The scenario Driver steers; ``pedals(t, v_forward)`` -> (throttle, brake) or None
    (then the Driver's own speed control)."""

    def __init__(self, inner, pedals: Pedals):
        self.inner = inner
        self.pedals = pedals

    def reset(self) -> None:
        self.inner.reset()

    def commands(self, t: float, chassis: ChassisState) -> Commands:
        cmd = self.inner.commands(t, chassis)
        forced = self.pedals(t, float(chassis.C_m_w[:, 1] @ chassis.v_w))
        if forced is None:
            return cmd
        return Commands(throttle=forced[0], brake=forced[1], steer=cmd.steer)

    def chassis_force_w(self, t: float, chassis: ChassisState) -> np.ndarray:
        return self.inner.chassis_force_w(t, chassis)


def _scenario(
    duration_s: float, segments: list[dict], speed: list[tuple[float, float]], terrain: dict
) -> Scenario:
    return parse_scenario(
        {
            "name": "physics-behaviour",
            "duration_s": duration_s,
            "origin": {"heading_deg": 90.0},
            "route": {"segments": segments, "transition_m": 10.0},
            "speed_profile": [{"t_s": t, "speed_mps": v} for t, v in speed],
            "terrain": {"roughness_rms_m": 0.0, **terrain},
            "sensors": {"ideal": True},
        }
    )


def _drive(sc: Scenario, pedals: Pedals | None = None) -> dict[str, np.ndarray]:
    """Per-step records from t = 0: t, v_forward (m/s), omega (4,) rad/s, slip_ratio (4,),
    side_slip_deg (the truth column), yaw_rate (rad/s)."""
    sim = PhysicsSim(sc, 0)
    if pedals is not None:
        sim.driver = PedalOverride(sim.driver, pedals)
    builder = TruthBuilder(sc)
    st = sim.settle()
    rec: dict[str, list] = {k: [] for k in ("t", "v", "omega", "sr", "ss", "yaw_rate")}
    for i in range(round(sc.duration_s * sc.physics.rate_hz) + 1):
        if i:
            st = sim.step()
        row = builder.step(st)
        rec["t"].append(row.t)
        rec["v"].append(float(st.C_m_w[:, 1] @ st.v_w))
        rec["omega"].append(st.wheels.omega)
        rec["sr"].append(st.wheels.slip_ratio)
        rec["ss"].append(row.side_slip_deg)
        rec["yaw_rate"].append(float(st.omega_wm_m[2]))
    sim.close()
    return {k: np.array(v) for k, v in rec.items()}


def _throttle_for_accel(a: float, v: float, p: VehicleParams = PARAMS) -> float:
    """Open-loop throttle for forward acceleration a (m/s^2) at speed v on a level road:
    (m + 4 I_w / r^2) a + rolling + drag, shared by the two driven wheels."""
    m_eff = p.mass + 4.0 * p.wheel_inertia / p.wheel_radius**2
    f = m_eff * a + p.rolling_resistance * p.mass * G + 0.5 * p.air_density * p.drag_area * v * v
    return min(0.5 * f * p.wheel_radius / p.max_drive_torque, 1.0)


def _win(r: dict[str, np.ndarray], t0: float, t1: float) -> np.ndarray:
    return (r["t"] >= t0) & (r["t"] <= t1)


def _ice_run(pedals: Pedals) -> dict[str, np.ndarray]:
    # 0 -> 8 m/s in 4 s on a dry road (16 m), ice from s = 20 m (reached at ~4.5 s).
    sc = _scenario(
        7.0,
        [{"length_m": 400.0}],
        [(0.0, 0.0), (4.0, 8.0), (7.0, 8.0)],
        {"patches": [{"s_start_m": 20.0, "s_end_m": 400.0, "mu": MU_ICE}]},
    )
    return _drive(sc, pedals)


@pytest.fixture(scope="module")
def traction_run() -> dict[str, np.ndarray]:
    a = 0.2 * G
    sc = _scenario(7.0, [{"length_m": 400.0}], [(0.0, 0.0)], {})
    return _drive(sc, lambda t, v: (_throttle_for_accel(a, v), 0.0) if t >= 0.5 else None)


def test_a_few_percent_rear_slip_under_0_2g_traction(traction_run):
    r = traction_run
    m = _win(r, 3.0, 7.0)  # above v_low = 4 m/s, after the start transient
    accel = np.polyfit(r["t"][m], r["v"][m], 1)[0]
    # Precondition: the open-loop throttle does give ~0.2 g (10 %: the force balance
    # ignores load transfer effects on rolling resistance and the tyres' slip losses).
    assert accel == pytest.approx(0.2 * G, rel=0.10)
    rear = r["sr"][m][:, 2:]
    # Real tyres: slip stiffness ~15-30 Fz per unit slip -> 0.7-2.5 % at 0.2 g on the
    # driven axle; the brief's band 0.5-5 %.
    assert np.all(rear > 0.005) and np.all(rear < 0.05)
    front = r["sr"][m][:, :2]
    assert np.all(np.abs(front) < 0.005)  # free-rolling wheels: rolling resistance only


@pytest.fixture(scope="module")
def turn_run() -> dict[str, np.ndarray]:
    R = 50.0
    v = math.sqrt(0.3 * G * R)  # 12.13 m/s: 0.3 g
    # 0 -> v in 6 s (36 m), left turn R 50 m from s = 50 m (full curvature ~55-124 m,
    # reached at ~7.5 s and left at ~13 s).
    sc = _scenario(
        12.5,
        [
            {"length_m": 50.0},
            {"length_m": 0.5 * math.pi * R, "turn_deg": 90.0},
            {"length_m": 100.0},
        ],
        [(0.0, 0.0), (6.0, v), (12.5, v)],
        {},
    )
    return _drive(sc)


def test_steady_turn_has_a_side_slip_angle(turn_run):
    r = turn_run
    m = _win(r, 9.5, 12.5)
    ay = float(np.mean(r["v"][m] * r["yaw_rate"][m]))
    # Precondition: a steady ~0.3 g left turn (15 %: the driver's route tracking).
    assert ay == pytest.approx(0.3 * G, rel=0.15)
    ss = r["ss"][m]
    # A kinematic (slip-free) car has zero side slip at the rear axle; real rear tyres
    # need a slip angle ~0.5-1 deg at 0.3 g, so the rear axle's velocity points outside
    # the turn (right of the nose: negative) by more than 0.2 deg, all through the turn.
    assert np.all(ss < -0.2)
    assert np.all(ss > -3.0)  # but no slide: 0.3 g is far below mu g = 0.9 g


@pytest.fixture(scope="module")
def ice_throttle_run() -> dict[str, np.ndarray]:
    return _ice_run(lambda t, v: (1.0, 0.0) if 5.0 <= t < 6.5 else None)


def test_full_throttle_on_ice_spins_the_driven_wheels(ice_throttle_run):
    r = ice_throttle_run
    m = _win(r, 5.5, 6.5)
    rear = r["sr"][m][:, 2:]
    # Drive torque 1200 N m per wheel against mu Fz r ~ 140 N m of grip: the rear
    # wheels must spin up far beyond a few percent of slip.
    assert np.all(rear > 0.3)
    assert np.all(r["omega"][m][:, 2:] * PARAMS.wheel_radius > 1.3 * r["v"][m][:, None])
    front = r["sr"][m][:, :2]
    assert np.all(np.abs(front) < 0.02)  # undriven wheels keep rolling (2 %: ice grip)


@pytest.fixture(scope="module")
def ice_brake_run() -> dict[str, np.ndarray]:
    return _ice_run(lambda t, v: (0.0, 1.0) if 5.0 <= t < 7.0 else None)


def test_full_brake_on_ice_locks_the_wheels(ice_brake_run):
    r = ice_brake_run
    m = _win(r, 5.3, 7.0)  # after 0.3 s for the wheels to stop
    v = r["v"][m]
    assert np.all(v > 2.0)  # still moving: a lock, not a stop
    assert np.all(np.abs(r["omega"][m]) * PARAMS.wheel_radius < 0.1 * v[:, None])


def test_locked_wheel_deceleration_is_about_mu_g(ice_brake_run):
    r = ice_brake_run
    m = _win(r, 5.3, 7.0)
    decel = -np.polyfit(r["t"][m], r["v"][m], 1)[0]
    # A locked tyre slides at its sliding friction, 0.7-0.9 of the peak mu on real roads
    # (here sin(C_x pi / 2) = 0.81 by the shape factor), plus rolling/aero drag: within
    # 30 % of mu g.
    assert decel == pytest.approx(MU_ICE * G, rel=0.30)


@pytest.fixture(scope="module")
def crown_run() -> dict[str, np.ndarray]:
    # 0 -> 15 m/s in 5 s, then steady, in the right lane of a road crowned at 2.5 %
    # (its crown line 1.75 m left of the lane centre): the lane falls 2.5 % to the right.
    sc = _scenario(
        14.0,
        [{"length_m": 400.0}],
        [(0.0, 0.0), (5.0, 15.0), (14.0, 15.0)],
        {"crown_percent": 2.5, "crown_offset_m": 1.75},
    )
    return _drive(sc)


def test_a_crowned_road_pushes_the_car_off_its_axis(crown_run):
    """Gravity's component down the crown's fall, W k, must be carried by the tyres: at
    the rear axle (its share of the weight) through a slip angle F / C_alpha(Fz), the
    velocity pointing right of the nose (down the slope). The driver steers the car
    straight, so it is a steady side slip no slip-free model has."""
    p, k = PARAMS, 0.025
    fz_rear = static_loads(p)[2]
    c_alpha = (
        p.p_ky1
        * p.fz_nominal
        * math.sin(2.0 * math.atan(fz_rear / (p.p_ky2 * p.fz_nominal)))
        * p.rear_cornering_factor
    )
    expected_deg = -math.degrees(fz_rear * k / c_alpha)  # about -0.049 deg
    m = _win(crown_run, 8.0, 14.0)
    assert float(np.mean(crown_run["v"][m])) == pytest.approx(15.0, abs=0.3)  # precondition
    assert float(np.mean(crown_run["ss"][m])) == pytest.approx(expected_deg, rel=0.15)
