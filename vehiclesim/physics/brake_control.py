"""Pedal actuators, anti-lock brakes and traction control (pure maths, compiled).

What the controllers see is what a production system sees: the four wheel speeds (and
whether a wheel has left the ground, which ride-height sensors or the wheel's response
to a small pressure tell it), never the true vehicle speed.

Actuators
    Throttle and brake pressure follow the driver's pedals at most at
    ``throttle_rate`` / ``brake_rate`` (full range per second; 0: at once).

Anti-lock brakes (per wheel; the cycle of Bosch's ABS, Bosch Automotive Handbook, "Antilock
braking system": pressure build-up, hold, release by wheel deceleration and slip)
    Reference speed: the integral of the forward acceleration the ESC's sensor cluster
    measures, pulled up to the fastest wheel's rim speed at once (of the undriven wheels
    while the engine drives) and down towards it no faster than ``REF_MARGIN_MPS2`` (a
    braked wheel never turns faster than the car).
    Slip ``(v_ref - omega r) / v_ref`` and the rim deceleration (low-passed over 5 ms)
    drive four phases: APPLY (pressure follows the pedal), RELEASE when the rim
    deceleration passes ``decel_threshold`` with some slip, or the slip passes
    ``slip_threshold`` (pressure dumped at ``DUMP_RATE``; the pressure at that moment is
    remembered as the lock pressure, not below ``LOCK_MEMORY`` of the last), HOLD once
    the wheel stops slowing down, REAPPLY when it has recovered (slip below half the
    threshold, no longer accelerating): a fast build-up (``FAST_RATE``) to
    ``REAPPLY_STEP`` of the lock pressure, then a slow rise at ``REAPPLY_RATE`` lock
    pressures per second until the wheel starts to lock again. The cycle is a few Hz on
    any friction because the rates are relative to the lock pressure the wheel found. A
    wheel in the air holds a low pressure (it would lock at once) and reapplies on
    landing.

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
DUMP_RATE = 12.0  # 1/s, full brake to zero in 83 ms
LOCK_MIN_SLIP = 0.6  # a deceleration alarm counts from this fraction of the slip threshold
LOCK_MEMORY = 0.8  # a new lock pressure is at least this fraction of the last one
REAPPLY_STEP = 0.85  # fraction of the lock pressure restored fast
FAST_RATE = 6.0  # 1/s, the fast build-up
REAPPLY_RATE = 3.0  # lock pressures per second of slow build-up
AIR_PRESSURE = 0.05  # brake fraction held on a wheel in the air
DECEL_TAU_S = 0.005  # s, low-pass of the rim deceleration
REF_MARGIN_MPS2 = 0.5  # m/s^2: the reference falls towards the wheels at most this fast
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
        ("v_ref", np.float64),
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
    decel_threshold: float = 60.0  # m/s^2 at the rim
    slip_threshold: float = 0.15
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
    # Reference speed: the accelerometer's prediction, pulled up to the fastest wheel
    # (no wheel turns faster than the car while braking) and down towards it at most
    # REF_MARGIN_MPS2 faster than the accelerometer says.
    v_pred = st["v_ref"] + a_fwd * dt
    v_ref = vmax if vmax > v_pred else max(vmax, v_pred - REF_MARGIN_MPS2 * dt)
    st["v_ref"] = v_ref
    vden = max(v_ref, 1.0)
    s_th = cfg["slip_threshold"]
    for i in range(4):
        p = brk
        if cfg["abs_on"] != 0.0 and brk > 0.0 and v_ref > 1.0:
            slip = (v_ref - omega[i] * r) / vden
            p = _abs_wheel(cfg, st, i, brk, slip, s_th, in_contact[i], dt)
        else:
            st["phase"][i] = APPLY
            st["pressure"][i] = brk
        out[i] = p * brake_torque[i]
    if cfg["tc_on"] == 0.0:
        return thr
    return _traction(cfg, st, thr, omega, in_contact, dt, out)


@jit
def _abs_wheel(cfg, st, i, demand, slip, s_th, contact, dt):  # type: ignore[no-untyped-def]
    """The ABS phase machine of wheel i: returns its brake fraction."""
    ph = st["phase"][i]
    p = st["pressure"][i]
    dec = st["decel"][i]
    lock = st["p_lock"][i]
    d_th = cfg["decel_threshold"]
    if contact == 0.0:
        ph = HOLD
        p = min(p, AIR_PRESSURE * demand)
    elif ph in (APPLY, REAPPLY):
        if (dec > d_th and slip > LOCK_MIN_SLIP * s_th) or slip > s_th:
            ph = RELEASE
            lock = max(p, LOCK_MEMORY * lock)
        elif ph == APPLY:
            p = demand
        else:
            # fast back to REAPPLY_STEP of the lock pressure, then slowly on
            rise = FAST_RATE if p < REAPPLY_STEP * lock else REAPPLY_RATE * lock
            p = min(p + rise * dt, demand)
            lock = max(lock, p)  # past the old lock pressure: the road holds more
            if p >= demand:
                ph = APPLY
    elif ph == RELEASE:
        p = max(p - DUMP_RATE * dt, 0.0)
        if dec < 0.0:  # the wheel has stopped slowing down: hold
            ph = HOLD
    elif dec > -0.1 * d_th:  # HOLD and no longer spinning up
        if slip < 0.5 * s_th:  # recovered: build up again
            ph = REAPPLY
        elif slip > s_th:  # still sliding at the held pressure: release further
            ph = RELEASE
    st["phase"][i] = ph
    st["pressure"][i] = p
    st["p_lock"][i] = lock
    return p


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
