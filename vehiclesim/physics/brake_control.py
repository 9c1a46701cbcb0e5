"""Pedal actuators, anti-lock brakes and traction control (pure maths, compiled).

What the controllers see is what a production system sees: the four wheel speeds (and
whether a wheel has left the ground, which ride-height sensors or the wheel's response
to a small pressure tell it), never the true vehicle speed.

Actuators
    Throttle and brake pressure follow the driver's pedals at most at
    ``throttle_rate`` / ``brake_rate`` (full range per second; 0: at once).

Anti-lock brakes (per wheel; the control cycle of Bosch's ABS, Bosch Automotive
Handbook, "Antilock braking system": pressure build-up, hold and reduction switched by
wheel deceleration and slip thresholds, a stepped build-up after each cycle)
    Reference speed: the fastest wheel's rim speed (of the undriven wheels while the
    engine drives) until the brake is pressed; then the integral of the forward
    acceleration the ESC's sensor cluster measures, pulled towards the fastest wheel
    up at most ``REF_RISE_MPS2`` and down at most ``REF_MARGIN_MPS2`` faster than the
    integral (a braked wheel never turns faster than the car for long, and a wheel
    recovering from a lock overshoots it for a moment). The same acceleration, low-passed
    (``A_VEH_TAU_S``), is the friction the car uses, ``mu_u = -a / g``: the thresholds
    scale with it, so they follow the surface (a tyre's peak slip and the deceleration
    an over-braked wheel shows both shrink with the friction).
    Thresholds: slip ``s_th = max(slip_threshold mu, MIN_SLIP) + DV_MIN_MPS / v_ref``;
    wheel deceleration beyond the car's ``d_th = max(decel_threshold mu, MIN_DECEL_MPS2)``
    with ``mu`` at least ``MU_PRIOR`` until the first release of a stop (the onset of
    braking tells nothing of the surface; the first wheel to lock does), then the most
    friction the car has used, falling by ``MU_DECAY_PER_S`` (braking less after a
    release does not make the road slippery; a slippery stretch makes it fall). Below
    ``V_OFF_MPS`` the pedal acts directly.
    Phases: APPLY (pressure follows the pedal through the inlet valve) -> RELEASE when the
    slip passes ``s_th``, or the rim decelerates ``d_th`` faster than the car with half
    that slip (the pressure then is the lock pressure, at least ``LOCK_MEMORY`` of the
    last): the outlet valve dumps -> HOLD once the rim stops slowing faster than the
    car or the slip has recovered -> REAPPLY when the slip is back
    under ``RECOVER`` s_th or after ``HOLD_MAX_S`` at a steady slip (further RELEASE if
    it still slides at the held pressure):
    the inlet valve restores ``REAPPLY_STEP`` of the lock pressure, then pulses raise it
    by ``REAPPLY_RATE`` lock pressures per second until the wheel starts to lock again.
    Hydraulics (pressure as a fraction of full brake): the valves are orifices, so the
    flow goes with the square root of the pressure difference: build ``dp/dt = K_BUILD
    sqrt(p_pedal - p)``, dump ``dp/dt = -K_DUMP sqrt(p)`` (full pressure built in
    ``2 / K_BUILD`` = 0.2 s, dumped in ``2 / K_DUMP`` = 0.1 s). A wheel in the air holds
    a low pressure (it would lock at once) and reapplies on landing.

Traction control ("system")
    Driven-wheel slip against the undriven (front) wheels' mean rim speed; a PI
    controller cuts the engine torque (a factor 0..1 on the throttle) when the larger
    driven slip exceeds ``target_slip + margin / v``, with anti-windup; a brake on a
    single driven wheel that spins more than the other (``TC_BRAKE_GAIN``, N m per m/s
    of rim speed over the other wheel) acts as the limited-slip the open differential
    lacks. Both driven wheels in the air: the torque factor falls to 0 (no spin-up in
    the air) and rises again at ``TC_RECOVER_RATE`` after landing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compiled import jit

APPLY, RELEASE, HOLD, REAPPLY = 0, 1, 2, 3
K_BUILD = 10.0  # 1/s: inlet valve, dp/dt = K sqrt(p_pedal - p)
K_DUMP = 20.0  # 1/s: outlet valve, dp/dt = -K sqrt(p)
MIN_SLIP = 0.02  # slip threshold floor (wheel-speed resolution, road noise)
MIN_DECEL_MPS2 = 2.0  # floor of the deceleration threshold, m/s^2 beyond the car's
RECOVER = 0.5  # slip, in thresholds, under which a held wheel has recovered
REAPPLY_STEP = 0.8  # fraction of the lock pressure restored at once
REAPPLY_RATE = 1.0  # lock pressures per second of pulsed build-up
MU_PRIOR = 1.0  # friction the thresholds assume until the first pressure release
A_VEH_TAU_S = 0.02  # s, low-pass of the car's deceleration (the friction in use)
HOLD_MAX_S = 0.15  # s: a wheel held this long at a steady slip builds up again
AIR_PRESSURE = 0.05  # brake fraction held on a wheel in the air
DECEL_TAU_S = 0.005  # s, low-pass of the rim deceleration
REF_MARGIN_MPS2 = 0.1  # m/s^2: the reference falls towards the wheels at most this fast
REF_RISE_MPS2 = 1.0  # m/s^2: braking, the reference rises towards the wheels at most this fast
MU_DECAY_PER_S = 0.5  # friction estimate's fall per second below the friction in use
DV_MIN_MPS = 0.3  # m/s added to the slip threshold (wheel-speed noise at low speed)
V_OFF_MPS = 1.5  # m/s: below this reference speed the ABS leaves the brakes to the pedal
LOCK_MEMORY = 0.7  # a new lock pressure is at least this fraction of the last one
TC_KP = 4.0  # torque factor per unit slip over the target
TC_KI = 40.0  # torque factor per unit slip and second
TC_BRAKE_GAIN = 300.0  # N m per m/s of one driven wheel's rim speed over the other's
TC_RECOVER_RATE = 2.0  # 1/s, torque factor recovery after a landing

# Controller state: per wheel the phase, the applied brake fraction, the lock pressure,
# the previous omega and the low-passed rim deceleration; the reference speed and its
# deceleration; the actuators' outputs; the traction control's torque factor and
# integral.
STATE_DTYPE = np.dtype(
    [
        ("phase", np.float64, 4),
        ("pressure", np.float64, 4),
        ("p_lock", np.float64, 4),
        ("omega_prev", np.float64, 4),
        ("decel", np.float64, 4),
        ("timer", np.float64, 4),
        ("v_ref", np.float64),
        ("a_veh", np.float64),
        ("abs_active", np.float64),
        ("mu_est", np.float64),
        ("throttle", np.float64),
        ("brake", np.float64),
        ("tc_factor", np.float64),
        ("tc_integ", np.float64),
        ("started", np.float64),
    ]
)
SETTINGS_DTYPE = np.dtype(
    [
        (n, np.float64)
        for n in (
            "abs_on",
            "tc_on",
            "throttle_rate",
            "brake_rate",
            "decel_threshold",
            "slip_threshold",
            "target_slip",
            "margin",
            "wheel_radius",
        )
    ]
)


@dataclass(frozen=True, slots=True)
class ControlSettings:
    """Switches and thresholds (SI; rates full range per second, 0: no limit)."""

    abs_on: bool = False
    tc_on: bool = False
    throttle_rate: float = 0.0
    brake_rate: float = 0.0
    decel_threshold: float = 30.0  # m/s^2 at the rim beyond the car's, per unit friction
    slip_threshold: float = 0.15  # at unit friction
    target_slip: float = 0.03
    margin: float = 0.3  # m/s
    wheel_radius: float = 0.31

    def record(self) -> np.ndarray:
        rec = np.zeros((), SETTINGS_DTYPE)
        for n in SETTINGS_DTYPE.names:
            rec[n] = float(getattr(self, n))
        return rec


def initial_state() -> np.ndarray:
    """A 0-d STATE_DTYPE record: brakes released, full torque, not started."""
    st = np.zeros((), STATE_DTYPE)
    st["tc_factor"] = 1.0
    return st


@jit
def _rate_limit(x, target, rate, dt):  # type: ignore[no-untyped-def]
    if rate <= 0.0:
        return target
    step = rate * dt
    return min(max(target, x - step), x + step)


@jit
def control_step(cfg, st, throttle, brake, omega, in_contact, a_fwd, dt, brake_torque, out):  # type: ignore[no-untyped-def]
    """One step of the actuators, ABS and TC (see the module docstring), in place on
    ``st`` (0-d STATE_DTYPE record); cfg a SETTINGS_DTYPE record. throttle, brake the
    driver's pedals (0..1); omega (4,) rad/s and in_contact (4,) (1.0 / 0.0) the wheels
    after the last step; a_fwd m/s^2 the chassis's forward acceleration (the ESC
    sensor cluster's accelerometer, here without its gravity and bias); brake_torque
    (4,) N m at full pressure. Fills ``out`` (4,) with the brake torques (N m) and
    returns the throttle to apply (0..1)."""
    r = cfg["wheel_radius"]
    thr = _rate_limit(st["throttle"], throttle, cfg["throttle_rate"], dt)
    brk = _rate_limit(st["brake"], brake, cfg["brake_rate"], dt)
    st["throttle"], st["brake"] = thr, brk
    om_prev = st["omega_prev"]
    if st["started"] == 0.0:
        for i in range(4):
            om_prev[i] = omega[i]
        st["v_ref"] = max(omega[0], omega[1], omega[2], omega[3]) * r
        st["started"] = 1.0
    # Rim decelerations and the reference speed.
    dec = st["decel"]
    a = dt / (DECEL_TAU_S + dt)
    vmax = 0.0
    for i in range(4):
        raw = -(omega[i] - om_prev[i]) * r / dt
        dec[i] += a * (raw - dec[i])
        om_prev[i] = omega[i]
        # A driven wheel under torque, or a wheel spinning up hard (overshooting as it
        # recovers from a lock), is no reference.
        if (i < 2 or thr <= 0.0) and dec[i] > -0.5 * cfg["decel_threshold"]:
            vmax = max(vmax, omega[i] * r)
    v_ref, s_th, d_th = _reference(cfg, st, brk, vmax, a_fwd, dt)
    vden = max(v_ref, 1.0)
    abs_on = cfg["abs_on"] != 0.0
    for i in range(4):
        p = brk
        if abs_on and brk > 0.0 and v_ref > V_OFF_MPS:
            slip = (v_ref - omega[i] * r) / vden
            excess = dec[i] + st["a_veh"]  # rim deceleration beyond the car's
            p = _abs_wheel(st, i, brk, slip, excess, s_th, d_th, in_contact[i], dt)
        else:
            st["phase"][i] = APPLY
            st["pressure"][i] = brk
        out[i] = p * brake_torque[i]
    if cfg["tc_on"] == 0.0:
        return thr
    return _traction(cfg, st, thr, omega, in_contact, dt, out)


@jit
def _reference(cfg, st, brk, vmax, a_fwd, dt):  # type: ignore[no-untyped-def]
    """The reference speed (m/s) and the slip and deceleration thresholds of this step
    (see the module docstring); updates the estimates in ``st``."""
    # Reference speed: the free wheels while nobody brakes; braking, the
    # accelerometer's prediction, pulled towards the fastest wheel no faster than
    # REF_RISE_MPS2 (a wheel recovering from a lock overshoots the car for a moment)
    # and down towards it at most REF_MARGIN_MPS2 faster than the accelerometer says.
    v_pred = st["v_ref"] + a_fwd * dt
    if brk <= 0.0:
        v_ref = vmax
    elif vmax > v_pred:
        v_ref = min(vmax, v_pred + REF_RISE_MPS2 * dt)
    else:
        v_ref = max(vmax, v_pred - REF_MARGIN_MPS2 * dt)
    st["v_ref"] = v_ref
    vden = max(v_ref, 1.0)
    if cfg["abs_on"] != 0.0:
        st["a_veh"] += dt / (A_VEH_TAU_S + dt) * (a_fwd - st["a_veh"])
    mu_u = max(-st["a_veh"], 0.0) / 9.80665
    if brk <= 0.0 or v_ref <= V_OFF_MPS:
        st["abs_active"] = 0.0
    if st["abs_active"] == 0.0:
        mu = max(mu_u, MU_PRIOR)  # until a wheel has shown where the surface peaks
        st["mu_est"] = mu_u
    else:
        # the surface's friction: the most the car used lately (braking less after a
        # release does not make the road slippery)
        mu = max(mu_u, st["mu_est"] - MU_DECAY_PER_S * dt)
        st["mu_est"] = mu
    s_th = max(cfg["slip_threshold"] * mu, MIN_SLIP) + DV_MIN_MPS / vden
    d_th = max(cfg["decel_threshold"] * mu, MIN_DECEL_MPS2)
    return v_ref, s_th, d_th


@jit
def _abs_wheel(st, i, demand, slip, excess, s_th, d_th, contact, dt):  # type: ignore[no-untyped-def]
    """The ABS phase machine and valves of wheel i: returns its brake fraction."""
    ph = st["phase"][i]
    p = st["pressure"][i]
    lock = st["p_lock"][i]
    if contact == 0.0:
        ph = HOLD
        p = min(p, AIR_PRESSURE * demand)
    elif ph in (APPLY, REAPPLY):
        if slip > s_th or (excess > d_th and slip > 0.5 * s_th):
            ph = RELEASE
            lock = max(p, LOCK_MEMORY * lock)
            st["abs_active"] = 1.0
        elif ph == APPLY:
            p = _build(p, demand, dt)
        else:
            target = REAPPLY_STEP * lock
            if p < target:
                p = min(_build(p, demand, dt), target)
            else:
                p = min(p + REAPPLY_RATE * lock * dt, _build(p, demand, dt))
            if p >= demand:
                ph = APPLY
    elif ph == RELEASE:
        p -= K_DUMP * np.sqrt(max(p, 0.0)) * dt
        p = max(p, 0.0)
        if excess < 0.0 or slip < RECOVER * s_th:  # no longer slowing faster than the car
            ph = HOLD
    elif slip < RECOVER * s_th or st["timer"][i] > HOLD_MAX_S:  # HOLD, recovered
        ph = REAPPLY
    elif slip > s_th and excess > 0.0:  # still sliding at the held pressure
        ph = RELEASE
    if ph != st["phase"][i]:
        st["timer"][i] = 0.0
    else:
        st["timer"][i] += dt
    st["phase"][i] = ph
    st["pressure"][i] = p
    st["p_lock"][i] = lock
    return p


@jit
def _build(p, demand, dt):  # type: ignore[no-untyped-def]
    """Pressure after a step of the inlet valve open towards the pedal's ``demand``
    (never past it; a pedal released below the wheel's pressure takes it down)."""
    if demand <= p:
        return demand
    return min(p + K_BUILD * np.sqrt(demand - p) * dt, demand)


@jit
def _traction(cfg, st, thr, omega, in_contact, dt, out):  # type: ignore[no-untyped-def]
    """Traction control: the throttle after the engine torque cut; adds the brake on a
    single spinning driven wheel to ``out``."""
    r = cfg["wheel_radius"]
    v_f = 0.5 * (omega[0] + omega[1]) * r
    vd = max(abs(v_f), 1.0)
    v2, v3 = omega[2] * r, omega[3] * r
    slip = (max(v2, v3) - v_f) / vd
    target = cfg["target_slip"] + cfg["margin"] / vd
    airborne = in_contact[2] == 0.0 and in_contact[3] == 0.0
    f = st["tc_factor"]
    if airborne:
        f = 0.0
        st["tc_integ"] = 0.0
    else:
        e = slip - target
        integ = st["tc_integ"]
        if e > 0.0 or integ > 0.0:
            integ = max(integ + e * dt, 0.0)
        cut = TC_KP * max(e, 0.0) + TC_KI * integ
        if cut > 1.0 and e > 0.0:
            integ = st["tc_integ"]  # saturated: no further windup
        st["tc_integ"] = integ
        f = min(1.0 - min(cut, 1.0), f + TC_RECOVER_RATE * dt)
        f = max(f, 0.0)
    st["tc_factor"] = f
    # Brake on the faster driven wheel when it spins away from the other.
    dv = v2 - v3
    if thr > 0.0 and abs(dv) > cfg["margin"]:
        j = 2 if dv > 0.0 else 3
        out[j] += TC_BRAKE_GAIN * (abs(dv) - cfg["margin"])
    return thr * f


def controller_summary(st: np.ndarray) -> dict[str, float]:
    """The controller's state as plain numbers (tests, scripts)."""
    return {
        "v_ref": float(st["v_ref"]),
        "tc_factor": float(st["tc_factor"]),
        "throttle": float(st["throttle"]),
        "brake": float(st["brake"]),
        **{f"phase_{i}": float(st["phase"][i]) for i in range(4)},
        **{f"pressure_{i}": float(st["pressure"][i]) for i in range(4)},
    }
