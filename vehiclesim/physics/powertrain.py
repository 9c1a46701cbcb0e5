"""Engine, clutch and gearbox of the car (pure maths, compiled).

A mid-size rear-wheel-drive saloon's powertrain: a 2.0 l four-cylinder turbocharged
petrol engine mounted longitudinally behind the front axle, a single dry clutch, a
6-speed gearbox shifted by its own controller (an automated manual: the driver model
knows nothing of gears) and the final drive with an open differential.

Pedal
    The throttle the car receives (after the pedal actuator and the traction control)
    is the driver's wheel-torque demand as a fraction of the car's tractive envelope,
    ``throttle x min(T_max, P_max / omega)`` per driven wheel
    (:func:`vehiclesim.physics.wheel_kernels._drive_torque`), as a torque-structured engine
    management reads the pedal: the driver model's authority is then the same in every
    gear. The engine delivers it as far as its full-load curve allows in the gear
    engaged: ``T_e = T_w / (i_g i_f eta)``, at most ``T_full(n)`` (torque plateau, then
    the power limit, a fuel cut at the rev limit); with the pedal released and the
    clutch closed it drags (overrun fuel cut: friction and pumping). The delivered
    torque follows its target with a first-order lag (``torque_lag_s``: manifold
    filling, turbo and driveline wind-up lumped).

Engine speed
    Clutch closed: ``omega_e = i_g i_f (omega_rl + omega_rr) / 2`` (the wheels of the
    last step). The engine's inertia then loads the driven wheels: ``J_e (i_g i_f)^2 /
    2`` is added to each driven wheel's spin inertia (exact while both turn alike, the
    mass factor of a car in low gear; a wheel spinning alone sees twice the share the
    open differential would give it). Clutch open (standing, braking hard, during a
    shift) or slipping (moving off): the engine runs on its own towards the idle speed,
    the launch speed while the driver asks for torque (the clutch then passes the
    engine's torque to the wheels and closes once the gearbox input has caught up), or
    the next gear's synchronous speed in a shift. The clutch opens when the brake
    passes ``DECLUTCH_BRAKE`` and when the engine would fall below idle.

Gear changes
    Up when the next gear would turn the engine at ``n_after(p) = N_AFTER_0 + N_AFTER_1
    p`` (pedal p) and could give the demand (``UP_RESERVE`` of the kick-down limit),
    down when the engine falls below ``n_down(p) = N_DOWN_0 + N_DOWN_1 p`` or when the
    demand exceeds what the gear can give (kick-down), at least ``MIN_IN_GEAR_S`` after
    the last change. A change interrupts the torque for ``shift_time_s``: a quarter
    ramping down, half in neutral with the clutch open (the engine synchronised to the
    new gear), a quarter ramping up (the ignition cuts and restores the torque; the air
    path's lag does not delay it).

Vibration
    The engine's even orders through its mounts: :mod:`vehiclesim.physics.engine_mounts`.

Units SI (rad/s inside; rpm only in the parameter names that say so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from compiled import fields, jit, new_record, record_view

__all__ = [
    "PT_PARAMS_VIEW",
    "PT_STATE_VIEW",
    "PowertrainParams",
    "PowertrainState",
    "full_load_torque",
    "powertrain_step",
]

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
N_GEARS_MAX = 8
DECLUTCH_BRAKE = 0.3  # brake pedal above which the clutch is opened
MIN_IN_GEAR_S = 1.0  # s between gear changes (no hunting)
N_AFTER_0, N_AFTER_1 = 1300.0, 2200.0  # rpm: upshift once the next gear runs this fast
N_DOWN_0, N_DOWN_1 = 1050.0, 1500.0  # rpm: downshift below this
KICKDOWN = 0.95  # demand over the gear's full-load wheel torque that asks for a lower gear
UP_RESERVE = 0.9  # an upshift needs the next gear to give the demand with this margin
ENGINE_TAU_S = 0.15  # s, the free engine's speed response (idle governor, launch)
SYNC = 0.03  # relative speed difference at which a slipping clutch closes
ENGAGE = 1.25  # gearbox input over idle above which an open clutch closes again
LAUNCH_RPM = 1500.0  # rpm above idle at a launch with half the pedal or more


@dataclass(frozen=True)
class PowertrainParams:
    """The powertrain's numbers (SI; rpm where the name says so).

    Engine: 2.0 l turbocharged inline four (bore = stroke = 86 mm), 300 N m from 1500 to
    4500 rpm, 165 kW, idle 800 rpm, rev limit 6500 rpm. Gearbox: 6 speeds, final drive
    3.46, efficiency 0.92 (gears, final drive, joints). Mounts: vertical mode 10 Hz,
    roll mode 12 Hz (below idle firing / sqrt 2 = 18.9 Hz, so idle is isolated), loss
    factor 0.2.
    """

    enabled: float = 1.0
    bore_m: float = 0.086
    crank_radius_m: float = 0.043  # half the stroke
    conrod_m: float = 0.145
    reciprocating_kg: float = 0.55  # per cylinder: piston, pin, rings, a third of the rod
    engine_inertia: float = 0.15  # kg m^2: crank, flywheel, clutch, gearbox input
    displacement_m3: float = 2.0e-3
    idle_rpm: float = 800.0
    torque_max: float = 300.0  # N m, the plateau
    plateau_rpm: float = 1500.0  # rpm where it begins (turbo boost)
    torque_at_idle: float = 150.0  # N m at idle, linear up to the plateau
    power_max: float = 165e3  # W
    rev_limit_rpm: float = 6500.0
    # Friction mean effective pressure, Pa: f0 + f1 (n / 1000 rpm) + f2 (n / 1000 rpm)^2
    fmep0: float = 0.97e5
    fmep1: float = 0.15e5
    fmep2: float = 0.05e5
    pmep_closed: float = 0.6e5  # Pa, pumping with the throttle closed
    # Gas-torque harmonics per cylinder (tangential pressure, Pa): c_k0 + c_k1 IMEP
    gas2_0: float = 1.0e5
    gas2_1: float = 0.35
    gas4_0: float = 0.4e5
    gas4_1: float = 0.10
    gas_phase2: float = math.radians(30.0)  # order-2 gas torque peaks 15 deg after TDC
    gas_phase4: float = math.radians(60.0)
    n_gears: float = 6.0
    ratios: tuple[float, ...] = (4.11, 2.25, 1.40, 1.00, 0.80, 0.66)
    final_drive: float = 3.46
    efficiency: float = 0.92
    torque_lag_s: float = 0.12
    shift_time_s: float = 0.4
    mount_vertical_hz: float = 10.0
    mount_roll_hz: float = 12.0
    mount_loss_factor: float = 0.2
    # engine position (the block's centre) in m, from the rear axle centre
    engine_m: tuple[float, float, float] = (0.0, 2.45, 0.15)


@dataclass
class PowertrainRecord:
    """The kernel's view of :class:`PowertrainParams` (one float64 storage array)."""

    enabled: float = 0.0
    area_r: float = 0.0  # piston area x crank radius, m^3
    m_r: float = 0.0  # reciprocating mass x crank radius, kg m
    m_r2: float = 0.0
    lam: float = 0.0
    a4: float = 0.0  # lambda^3 / 4 + 15 lambda^5 / 128
    j_e: float = 0.0
    vd_4pi: float = 0.0  # displacement / 4 pi, m^3
    w_idle: float = 0.0
    t_max: float = 0.0
    w_plateau: float = 0.0
    t_idle: float = 0.0
    p_max: float = 0.0
    w_limit: float = 0.0
    fmep0: float = 0.0
    fmep1: float = 0.0
    fmep2: float = 0.0
    pmep: float = 0.0
    gas2_0: float = 0.0
    gas2_1: float = 0.0
    gas4_0: float = 0.0
    gas4_1: float = 0.0
    phase2: float = 0.0
    phase4: float = 0.0
    n_gears: float = 0.0
    ratio: np.ndarray = field(default=None, metadata={"shape": (N_GEARS_MAX,)})  # type: ignore[assignment]
    final: float = 0.0
    eta: float = 0.0
    lag_tau: float = 0.0
    t_down: float = 0.0
    t_neutral: float = 0.0
    t_up: float = 0.0
    f_vert: float = 0.0
    f_roll: float = 0.0
    loss: float = 0.0
    lever_m: np.ndarray = field(default=None, metadata={"shape": (3,)})  # type: ignore[assignment]


@dataclass
class PowertrainState:
    """The powertrain's state and its outputs of the last step (one storage array)."""

    started: float = 0.0
    gear: float = 1.0  # 1 .. n_gears
    target: float = 1.0  # the gear a shift goes to
    shift_t: float = -1.0  # s into the shift, -1: not shifting
    since_shift: float = 0.0  # s in the gear
    clutch: float = 0.0  # 0 open, 1 slipping, 2 closed
    omega_e: float = 0.0  # rad/s
    theta: float = 0.0  # rad, crank angle mod 2 pi
    torque: float = 0.0  # N m, the engine's delivered (lagged) brake torque
    wheel_torque: float = 0.0  # N m per driven wheel
    inertia_add: float = 0.0  # kg m^2 per driven wheel
    imep: float = 0.0  # Pa
    mount_force: float = 0.0  # N along z_m on the chassis, the step's mean
    mount_torque: float = 0.0  # N m about y_m on the chassis, the step's mean


PT_PARAMS_VIEW = record_view(PowertrainRecord)
PT_STATE_VIEW = record_view(PowertrainState)


def params_record(p: PowertrainParams, com_m: np.ndarray, enabled: bool = True) -> np.ndarray:
    """The float64 storage of the kernel's parameters; ``com_m`` (3,) m the chassis body's
    centre of mass in m (the vibration force's lever is from it)."""
    if not 1 <= len(p.ratios) <= N_GEARS_MAX or len(p.ratios) != int(p.n_gears):
        raise ValueError("PowertrainParams: n_gears must match the ratios (1 to 8)")
    arr = new_record(PowertrainRecord)
    f = fields(arr, PowertrainRecord)
    lam = p.crank_radius_m / p.conrod_m
    f.enabled = 1.0 if enabled and p.enabled else 0.0
    f.area_r = 0.25 * math.pi * p.bore_m**2 * p.crank_radius_m
    f.m_r = p.reciprocating_kg * p.crank_radius_m
    f.m_r2 = p.reciprocating_kg * p.crank_radius_m**2
    f.lam = lam
    f.a4 = lam**3 / 4.0 + 15.0 * lam**5 / 128.0
    f.j_e = p.engine_inertia
    f.vd_4pi = p.displacement_m3 / (4.0 * math.pi)
    f.w_idle = p.idle_rpm * RPM
    f.t_max = p.torque_max
    f.w_plateau = p.plateau_rpm * RPM
    f.t_idle = p.torque_at_idle
    f.p_max = p.power_max
    f.w_limit = p.rev_limit_rpm * RPM
    f.fmep0, f.fmep1, f.fmep2, f.pmep = p.fmep0, p.fmep1, p.fmep2, p.pmep_closed
    f.gas2_0, f.gas2_1, f.gas4_0, f.gas4_1 = p.gas2_0, p.gas2_1, p.gas4_0, p.gas4_1
    f.phase2, f.phase4 = p.gas_phase2, p.gas_phase4
    f.n_gears = float(len(p.ratios))
    f.ratio[: len(p.ratios)] = p.ratios
    f.final = p.final_drive
    f.eta = p.efficiency
    f.lag_tau = p.torque_lag_s
    f.t_down = 0.25 * p.shift_time_s
    f.t_neutral = 0.5 * p.shift_time_s
    f.t_up = 0.25 * p.shift_time_s
    f.f_vert, f.f_roll, f.loss = p.mount_vertical_hz, p.mount_roll_hz, p.mount_loss_factor
    f.lever_m[:] = np.asarray(p.engine_m, dtype=float) - np.asarray(com_m, dtype=float)
    return arr


def initial_state() -> np.ndarray:
    """Storage of a :class:`PowertrainState`: first gear, clutch open, not started (the
    first step puts the engine at idle)."""
    arr = new_record(PowertrainState)
    f = fields(arr, PowertrainState)
    f.gear = f.target = 1.0
    f.shift_t = -1.0
    return arr


def state_fields(arr: np.ndarray):  # type: ignore[no-untyped-def]
    """Attribute access to a state's storage (scripts, tests)."""
    return fields(arr, PowertrainState)


@jit
def full_load_torque(pt, w):  # type: ignore[no-untyped-def]
    """Full-load brake torque (N m) at engine speed w (rad/s): linear from idle to the
    plateau, the plateau, the power limit, a fuel cut over the last 200 rpm."""
    if w <= pt.w_idle:
        t = pt.t_idle
    elif w < pt.w_plateau:
        t = pt.t_idle + (pt.t_max - pt.t_idle) * (w - pt.w_idle) / (pt.w_plateau - pt.w_idle)
    else:
        t = pt.t_max
    if w * t > pt.p_max:
        t = pt.p_max / w
    cut = (pt.w_limit - w) / (200.0 * 2.0 * math.pi / 60.0)
    if cut < 1.0:
        t *= max(cut, 0.0)
    return t


@jit
def _friction_mep(pt, w):  # type: ignore[no-untyped-def]
    """Friction mean effective pressure (Pa) at engine speed w (rad/s)."""
    k = w / (1000.0 * 2.0 * math.pi / 60.0)
    return pt.fmep0 + pt.fmep1 * k + pt.fmep2 * k * k


@jit
def _ratio(pt, gear):  # type: ignore[no-untyped-def]
    return pt.ratio[int(gear) - 1] * pt.final


@jit
def _rpm(w):  # type: ignore[no-untyped-def]
    return w / (2.0 * math.pi / 60.0)


@jit
def _gear_for_speed(pt, p, w_wheels):  # type: ignore[no-untyped-def]
    """The gear the schedule settles in at pedal p and wheel speed w_wheels (rad/s):
    the highest whose speed the next-lower gear's upshift rule reaches."""
    g = 1.0
    while g < pt.n_gears and _rpm(_ratio(pt, g + 1.0) * w_wheels) >= N_AFTER_0 + N_AFTER_1 * p:
        g += 1.0
    return g


@jit
def _shift_decision(pt, gear, p, w_in, demand_w):  # type: ignore[no-untyped-def]
    """The gear to change to (``gear``: no change) at pedal p, gearbox input speed w_in
    (rad/s) and wheel-torque demand demand_w (N m, both driven wheels)."""
    rpm = _rpm(w_in)
    ratio = _ratio(pt, gear)
    if gear < pt.n_gears:
        r_next = _ratio(pt, gear + 1.0)
        w_next = w_in * r_next / ratio
        # up when the next gear runs fast enough and can give the demand (else the
        # kick-down below would take it back), or at the rev limit
        can = demand_w <= KICKDOWN * UP_RESERVE * full_load_torque(pt, w_next) * r_next * pt.eta
        if (_rpm(w_next) >= N_AFTER_0 + N_AFTER_1 * p and can) or w_in > 0.97 * pt.w_limit:
            return gear + 1.0
    if gear > 1.0:
        lower = rpm * _ratio(pt, gear - 1.0) / ratio
        # not into a gear the upshift rule would leave at once (it looks at this rpm)
        if rpm < N_AFTER_0 + N_AFTER_1 * p:
            if rpm < N_DOWN_0 + N_DOWN_1 * p:
                return gear - 1.0
            avail = full_load_torque(pt, w_in) * ratio * pt.eta
            if demand_w > KICKDOWN * avail and lower < 0.9 * _rpm(pt.w_limit):
                return gear - 1.0
    return gear


@jit
def _gearbox(pt, s, p, w_wheels, demand_w, dt):  # type: ignore[no-untyped-def]
    """Gear changes: starts and advances a shift; returns (the torque factor of the
    shift, whether the gearbox is in neutral)."""
    s.since_shift += dt
    if s.shift_t >= 0.0:
        s.shift_t += dt
        if s.shift_t >= pt.t_down:
            s.gear = s.target  # the new gear goes in during the neutral phase
        if s.shift_t >= pt.t_down + pt.t_neutral + pt.t_up:
            s.shift_t = -1.0
    elif s.since_shift >= MIN_IN_GEAR_S and s.clutch == 2.0:
        g = _shift_decision(pt, s.gear, p, _ratio(pt, s.gear) * w_wheels, demand_w)
        if g != s.gear:
            s.target = g
            s.shift_t = 0.0
            s.since_shift = 0.0
    t = s.shift_t
    if t < 0.0:
        return 1.0, False
    if t < pt.t_down:
        return 1.0 - t / pt.t_down, False
    if t < pt.t_down + pt.t_neutral:
        return 0.0, True
    return min((t - pt.t_down - pt.t_neutral) / pt.t_up, 1.0), False


@jit
def _clutch(pt, s, p, brake, neutral, w_wheels):  # type: ignore[no-untyped-def]
    """The clutch's new state (0 open, 1 slipping, 2 closed); while it is open the
    gearbox preselects the gear for the speed (no torque flows, nothing is felt)."""
    w_in = _ratio(pt, s.gear) * w_wheels
    if neutral or brake > DECLUTCH_BRAKE:
        clutch = 0.0
    elif w_in >= pt.w_idle and (s.clutch == 2.0 or w_in >= (1.0 - SYNC) * s.omega_e):
        clutch = 2.0  # closed, or closing once the engine and the gearbox turn alike
    elif p > 0.0 or w_in >= ENGAGE * pt.w_idle:
        clutch = 1.0  # slipping: moving off, or engaging again after a shift or a stop
    else:
        clutch = 0.0
    if clutch == 0.0 and not neutral:
        s.gear = s.target = _gear_for_speed(pt, p, w_wheels)
    return clutch


@jit
def _engine_speed(pt, s, p, clutch, neutral, w_in, dt):  # type: ignore[no-untyped-def]
    """Engine speed (rad/s): the gearbox's through a closed clutch, else the free
    engine's first-order approach to its target (synchronising in a shift, the launch
    speed while moving off, idle)."""
    if clutch == 2.0:
        return w_in
    if neutral:
        target = max(w_in, pt.w_idle)
    elif clutch == 1.0:
        w_launch = pt.w_idle + LAUNCH_RPM * RPM * min(2.0 * p, 1.0)
        target = max(w_launch, w_in) if p > 0.0 else w_in
    else:
        target = pt.w_idle
    return s.omega_e + dt / (ENGINE_TAU_S + dt) * (target - s.omega_e)


@jit
def powertrain_step(pt, s, thr, brake, w_wheels, demand_w, dt):  # type: ignore[no-untyped-def]
    """One step: gearbox, clutch, engine speed and torque (see the module docstring).
    pt, s: PT_PARAMS_VIEW and PT_STATE_VIEW records; thr the throttle after the
    actuator and traction control (0..1; below 0 treated as 0); brake the brake demand
    (0..1); w_wheels rad/s the driven wheels' mean spin of the last step; demand_w N m
    the driver's wheel-torque demand (both driven wheels). Returns and writes
    ``s.wheel_torque`` (N m per driven wheel); writes ``s.inertia_add`` (kg m^2 per
    driven wheel) and the rest of the state."""
    p = thr if thr > 0.0 else 0.0
    if s.started == 0.0:
        s.omega_e = pt.w_idle
        s.started = 1.0
    factor, neutral = _gearbox(pt, s, p, w_wheels, demand_w, dt)
    clutch = _clutch(pt, s, p, brake, neutral, w_wheels)
    s.clutch = clutch
    ratio = _ratio(pt, s.gear)
    s.omega_e = _engine_speed(pt, s, p, clutch, neutral, ratio * w_wheels, dt)
    w_e = s.omega_e
    # Engine torque target: the demand through the gear, capped by the full-load curve;
    # overrun drag with the pedal released and the clutch closed; the air path's lag.
    # A shift cuts and restores the torque by the ignition, at once (the factor on the
    # lagged torque); nothing passes an open clutch.
    gear_ratio = ratio * pt.eta
    t_loss = pt.vd_4pi * (_friction_mep(pt, w_e) + pt.pmep)  # friction and pumping
    target = 0.0
    if (clutch != 0.0 or neutral) and p > 0.0:
        target = min(demand_w / gear_ratio, full_load_torque(pt, w_e))
    elif clutch == 2.0:
        target = -t_loss
    s.torque += (1.0 - math.exp(-dt / pt.lag_tau)) * (target - s.torque)
    if clutch == 0.0 and not neutral:
        s.torque = 0.0
    delivered = factor * s.torque if clutch != 0.0 else 0.0
    s.wheel_torque = 0.5 * delivered * gear_ratio
    s.inertia_add = 0.5 * pt.j_e * ratio * ratio if clutch == 2.0 else 0.0
    # Indicated mean effective pressure, T = IMEP Vd / (4 pi): combustion gives the
    # brake torque plus the losses; none in overrun (fuel cut); idling it holds the
    # engine up against its losses.
    ind = delivered + t_loss if delivered >= 0.0 else 0.0
    s.imep = (t_loss if clutch == 0.0 else ind) / pt.vd_4pi
    return s.wheel_torque
