"""The engine, clutch and gearbox (vehiclesim.physics.powertrain), the kernels alone and
one short PyBullet drive; and that the default car has none of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehiclesim.physics.car_step import wants_extended
from vehiclesim.physics.engine_mounts import mount_wrench
from vehiclesim.physics.powertrain import (
    PT_PARAMS_VIEW,
    PT_STATE_VIEW,
    RPM,
    PowertrainParams,
    full_load_torque,
    initial_state,
    params_record,
    powertrain_step,
    state_fields,
)
from vehiclesim.scenario import load_scenario, with_overrides

P = PowertrainParams()
DT = 1.0 / 400.0
R_WHEEL = 0.31


def _kernel(com=(0.0, 1.2, 0.24)):  # type: ignore[no-untyped-def]
    arr = params_record(P, np.asarray(com))
    return arr, arr.view(PT_PARAMS_VIEW)[0]


def _drive(speeds, thr, demand, brake=0.0):  # type: ignore[no-untyped-def]
    """Step the powertrain along wheel speeds (rad/s); per step (gear, clutch, rpm,
    wheel torque per driven wheel, added inertia)."""
    _, pt = _kernel()
    st = initial_state()
    s = st.view(PT_STATE_VIEW)[0]
    rows = []
    for w in speeds:
        tq = powertrain_step(pt, s, thr, brake, w, demand, DT)
        rows.append((s.gear, s.clutch, s.omega_e / RPM, tq, s.inertia_add))
    return np.array(rows), st


def test_full_load_curve() -> None:
    """Plateau 300 N m from 1500 rpm, 165 kW beyond 5250 rpm, nothing at the rev limit."""
    _, pt = _kernel()
    assert full_load_torque(pt, 3000 * RPM) == pytest.approx(300.0)
    w = 6000 * RPM
    assert full_load_torque(pt, w) * w == pytest.approx(165e3)
    assert full_load_torque(pt, 6500 * RPM) == 0.0
    assert full_load_torque(pt, 800 * RPM) == pytest.approx(150.0)


def test_closed_clutch_ties_the_engine_to_the_wheels() -> None:
    """At 15 m/s steady with a light pedal: a gear where the engine turns at wheels x
    ratio x final drive, the torque is the demand through the gear, the engine's
    inertia J (i_g i_f)^2 / 2 sits on each driven wheel."""
    w = 15.0 / R_WHEEL
    rows, st = _drive([w] * 2000, 0.05, 300.0)
    f = state_fields(st)
    ratio = P.ratios[int(f.gear) - 1] * P.final_drive
    assert f.clutch == 2.0
    assert f.omega_e == pytest.approx(w * ratio)
    # the demand through the gear, 300 / 2 per wheel: the lag (0.12 s) has had seconds
    assert rows[-1, 3] == pytest.approx(150.0, rel=1e-5)
    assert rows[-1, 4] == pytest.approx(0.5 * P.engine_inertia * ratio**2)
    # the gear the schedule holds: the next one would run below 1300 + 2200 p rpm
    if f.gear < len(P.ratios):
        next_rpm = w * P.ratios[int(f.gear)] * P.final_drive / RPM
        assert next_rpm < 1300 + 2200 * 0.05


def test_torque_is_capped_by_the_full_load_curve() -> None:
    """A demand beyond what the gear can give delivers the full-load torque through it."""
    w = 5.0 / R_WHEEL
    rows, st = _drive([w] * 800, 1.0, 1e5)
    f = state_fields(st)
    ratio = P.ratios[int(f.gear) - 1] * P.final_drive
    t_full = full_load_torque(_kernel()[1], f.omega_e)
    assert rows[-1, 3] == pytest.approx(0.5 * t_full * ratio * P.efficiency, rel=1e-6)


def test_a_gear_change_interrupts_the_torque_for_the_shift_time() -> None:
    """Wheels speeding up at 2 m/s^2 with a steady pedal: every upshift cuts the wheel
    torque to zero for the neutral half of shift_time_s, the whole dip (below 95 % of
    the torque before) lasts about shift_time_s, and the gears only go up."""
    speeds = np.arange(1.0, 25.0, 2.0 * DT) / R_WHEEL
    rows, _ = _drive(speeds, 0.3, 600.0)  # N m: 1 m/s^2 for the car, and its resistance
    gears = rows[:, 0]
    ups = np.flatnonzero(np.diff(gears) > 0)
    assert len(ups) >= 3 and not np.any(np.diff(gears) < 0)
    for k in ups[1:]:  # the first change may come while the clutch is still closing
        tq = rows[k - 200 : k + 300, 3]
        ref = tq[:80].mean()
        low = tq < 0.95 * ref
        zero = tq == 0.0
        assert zero.sum() * DT == pytest.approx(0.5 * P.shift_time_s, abs=2 * DT)
        assert low.sum() * DT == pytest.approx(P.shift_time_s, abs=0.1)


def test_standing_idle_and_moving_off() -> None:
    """Standing with the pedal released: clutch open, idle speed, no torque; a pedal
    slips the clutch at the launch speed and passes torque."""
    rows, _ = _drive([0.0] * 400, 0.0, 0.0)
    assert np.all(rows[:, 1] == 0.0) and np.all(rows[:, 3] == 0.0)
    assert rows[-1, 2] == pytest.approx(P.idle_rpm)
    rows, _ = _drive([0.0] * 400, 0.4, 1000.0)
    assert rows[-1, 1] == 1.0 and rows[-1, 3] > 100.0
    assert rows[-1, 2] > P.idle_rpm + 500.0


def test_mount_force_is_the_second_order_through_the_mount() -> None:
    """At a steady engine speed the vertical mount force over a crank revolution is the
    2nd and 4th order free force times the mount transmissibility; its first harmonic
    (over two revolutions) is absent: an inline four's first order balances. The same
    amplitudes with the step average undone."""
    arr, pt = _kernel()
    st = initial_state()
    s = st.view(PT_STATE_VIEW)[0]
    w = 1800 * RPM
    s.omega_e = w
    s.imep = 3e5
    n = 4000
    dt = 1.0 / 20000.0  # fine steps: the step average is then nearly the value itself
    force = np.empty(n)
    C = np.eye(3)
    for k in range(n):
        wr = np.zeros(6)
        mount_wrench(pt, s, dt, 400.0, C, wr)
        force[k] = wr[2]
    theta = w * dt * np.arange(n)
    lam = P.crank_radius_m / P.conrod_m
    amp2 = 4 * P.reciprocating_kg * P.crank_radius_m * w**2 * lam
    r2 = (2 * w / (2 * math.pi) / P.mount_vertical_hz) ** 2
    eta = P.mount_loss_factor
    h2 = math.hypot(1.0, eta) / math.hypot(1.0 - r2, eta)
    for k, expected in ((2, amp2 * h2), (1, 0.0)):
        c = 2.0 * np.mean(force * np.exp(-1j * k * theta))
        assert abs(c) == pytest.approx(expected, abs=1e-3 * amp2)
    # the 4th order is small: the lambda^3 / 4 term against lambda
    c4 = abs(2.0 * np.mean(force * np.exp(-4j * theta)))
    assert 0.0 < c4 < 0.05 * amp2
    assert arr.dtype == np.float64  # plain storage: no structured-array dispatch cost


def test_only_the_powertrain_switch_turns_it_on() -> None:
    """A scenario without the powertrain section keeps the massless drive map; the switch
    alone asks for the extended step."""
    sc = load_scenario("wheel-slip")
    assert not sc.powertrain.enabled and not wants_extended(sc)
    assert wants_extended(with_overrides(sc, **{"powertrain.enabled": True}))
    assert load_scenario("realistic-car").powertrain.enabled
