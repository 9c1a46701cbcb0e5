"""The driver: speed-profile and route following, and the scenario's scheduled events.

Pure maths (floats in, floats out, no pybullet) plus one thin stateful shell,
:class:`Driver`, which the simulation calls once per physics step.

Speed (longitudinal)
    The target speed is piecewise linear in time (``scenario.speed_profile``). The
    controller works in acceleration: feedforward from the profile's slope plus the
    level-road driving resistance (rolling + aero, grade-free: the grade is what the PI
    feedback removes), plus PI feedback on the speed error with a clamped, conditionally
    frozen integrator (anti-windup). The acceleration demand maps to throttle above zero
    and to brake below a small coast band, so the two pedals are never pressed together
    and a demand near zero does not chatter between them. With a zero target and the
    car (nearly) stopped the brake is held and the integrator cleared. The demand is
    clamped (+2 / -5 m/s^2: a driver catching up after a braking does not floor it),
    and a traction control fades the throttle out as the rear (driven) wheels' slip
    ratio passes 8 % (without it a rear-driven car recovering speed on ice spins round).
    Gains are in :class:`SpeedGains`; the pedal authorities come from VehicleParams.

Path (lateral)
    Reference point: the rear axle centre (the m-frame origin), whose path curvature in
    a kinematic bicycle is ``tan(delta) / L``. Steering = curvature feedforward
    ``atan(L kappa) + K_us v^2 kappa`` (Ackermann plus understeer allowance; kappa taken
    a short preview ahead to cover the steering lag) + linear feedback on the lateral
    offset e (+ left) and heading error. The feedback gains come from a speed-scheduled
    look-ahead distance ``L_d = max(L_d,min, T_la v)``: with ``k_e = L / L_d^2`` and
    ``k_psi = 2 zeta L / L_d`` the linearised offset dynamics of the kinematic bicycle
    are ``e'' + 2 zeta (v / L_d) e' + (v / L_d)^2 e = 0``: the offset decays over the
    same distance at every speed. A slow integral on e removes the steady offset that
    cross slope and tyre slip leave. The steering command is rate limited (30 deg/s).

Grip (what a driver feels through the wheel and the seat)
    The steering is held within a window about the front axle's direction of travel, of
    half-width the front tyres' peak slip angle on the lowest friction the driver sees
    (at the front axle and at the look-ahead point; the magic formula's peak slip is
    proportional to mu, ``VehicleParams`` gives it per unit mu): steering further only
    washes the front out. When the rear axle's side slip passes the rear tyres' peak
    (a slide), the driver blends, up to twice that peak, to catching it: the front's
    slip angle set against the yaw-rate error (countersteer, within the window), and
    the throttle lifted. Neither acts within the tyres' grip, so on a dry road they do
    not change the drive; without them a quarter-throttle burst on ice spins the car
    (tests/test_slide_recovery.py).

Events (``scenario.events``, tables in :mod:`vehiclesim.physics.driver_events`; the
speed profile in :mod:`vehiclesim.physics.speed_profile`)
    ``throttle`` / ``brake`` replace the controller's pedals with the given fraction for
    the event's duration (the other pedal released, the integrator frozen); ``steer``
    adds a road-wheel angle pulse (deg, + left) with raised-cosine edges, after the rate
    limiter, so it reaches the wheels as scripted; ``gust`` is a lateral force on the
    chassis (N, + to the right of the car) with the same smooth edges, returned by
    :meth:`Driver.chassis_force_w`.

Compiled
    The per-step maths are float kernels compiled by :func:`compiled.jit` (numba,
    or plain Python with ``ALIGN_NUMBA=0``); :meth:`Driver.step` is one kernel call.
    The gains and the pure control laws are in :mod:`vehiclesim.physics.driver_laws`;
    their public wrappers (``speed_control(..., gains)``, ...) call
    the same kernels. Gains and the driver's state are numpy structured records
    whose dtypes are generated from the dataclasses (``compiled.record_dtype``): a kernel
    reads ``g["kp"]`` (numba records, or numpy's when uncompiled); the profile, route
    curve and events are arrays (``SpeedProfile.array``, ``EventSchedule.tables``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from align.units import G0
from compiled import jit, record_dtype
from vehiclesim.physics.driver_events import (
    EventSchedule,
    pedal_override_at,
    pulse_sum,
)
from vehiclesim.physics.driver_laws import (
    SpeedGains,
    SteerGains,
    _lookahead_m,
    _speed_control,
    _steer_feedback,
    _steer_feedforward,
    rate_limit,
    travel_angle,
    wrap_angle,
)
from vehiclesim.physics.road_kernels import friction_patch_table, road_friction
from vehiclesim.physics.route import (
    RoutePath,
    _yaw_kappa_exact,
    curvature_breakpoints,
    route_project,
)
from vehiclesim.physics.speed_profile import (
    SpeedProfile,
    profile_at,
)
from vehiclesim.physics.vehicle import Commands, VehicleParams, peak_slip_angle, static_loads
from vehiclesim.scenario import Route, Scenario
from vehiclesim.truth.types import ChassisState

UNDERSTEER_DEFAULT_RAD_PER_MPS2 = 0.0021  # see gains_from_params


def _frozen_array(obj: object, name: str, value: np.ndarray) -> None:
    """Set the derived kernel array of a frozen dataclass (read-only: it mirrors the
    fields it was built from)."""
    value = np.ascontiguousarray(value, dtype=float)
    value.flags.writeable = False
    object.__setattr__(obj, name, value)


# -- route curvature and heading, scalar -----------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class PathCurve:
    """Scalar curvature and heading of a route for the per-step path: the same
    piecewise-linear curvature as :class:`RoutePath` (:func:`curvature_breakpoints`),
    evaluated by the route's compiled ``_yaw_kappa_exact``. Beyond the ends the
    curvature is 0 and the heading constant (straight extensions).

    knots    (n, 4): s_k (m), kappa_k (1/m), dkappa/ds per piece (1/m^2, last row 0),
             yaw_k (rad, CCW from north), the layout of ``RoutePath``'s breakpoints
    length_m the last s_k
    """

    knots: np.ndarray
    length_m: float

    @classmethod
    def from_route(cls, route: Route, yaw0: float) -> PathCurve:
        """yaw0: heading at s = 0 (rad, CCW from north, e.g. ``RoutePath.yaw(0.0)``)."""
        s_k, kappa_k = curvature_breakpoints(route)
        s_l, k_l = s_k.tolist(), kappa_k.tolist()
        dkds, yaw_k = [], [yaw0]
        for i in range(len(s_l) - 1):
            ds = s_l[i + 1] - s_l[i]
            dkds.append((k_l[i + 1] - k_l[i]) / ds if ds > 0.0 else 0.0)
            yaw_k.append(yaw_k[-1] + 0.5 * (k_l[i] + k_l[i + 1]) * ds)
        knots = np.ascontiguousarray(np.column_stack((s_l, k_l, [*dkds, 0.0], yaw_k)))
        knots.flags.writeable = False
        return cls(knots, s_l[-1])

    def curvature(self, s: float) -> float:
        """1/m, + left."""
        return _yaw_kappa_exact(self.knots, self.length_m, float(s))[1]

    def yaw(self, s: float) -> float:
        """Direction of travel, rad, CCW from north (unwrapped)."""
        return _yaw_kappa_exact(self.knots, self.length_m, float(s))[0]


# -- one control step -------------------------------------------------------------------

# The driver's constants (one record): the gains and the scalars the step needs. The
# profile knots, the route curve knots and the event tables are passed as arrays.
PARAMS_DTYPE = np.dtype(
    [
        ("speed", record_dtype(SpeedGains)),
        ("steer", record_dtype(SteerGains)),
        ("default_dt", np.float64),  # s: the step used when there is no previous one
        ("edge_s", np.float64),  # EventSchedule.edge_s
        ("route_h", np.float64),  # RoutePath.spacing_m
        ("route_l", np.float64),  # RoutePath.length_m
        ("curve_l", np.float64),  # PathCurve.length_m
        ("road_mu", np.float64),  # the road's friction outside the patches
    ]
)

# The driver's working record (io): state kept between steps, a projection supplied by
# the caller, and what the last step decided.
IO_DTYPE = np.dtype(
    [
        ("s", np.float64),
        ("speed_integ", np.float64),
        ("lat_integ", np.float64),
        ("steer_ctrl", np.float64),
        ("t_prev", np.float64),  # state; t_prev NaN: none
        ("given", np.bool_),
        ("given_s", np.float64),
        ("given_lat", np.float64),  # use once
        ("throttle", np.float64),
        ("brake", np.float64),
        ("steer", np.float64),
        ("pulse", np.float64),
        ("v_target", np.float64),
        ("v_forward", np.float64),
        ("lateral", np.float64),
        ("head_err", np.float64),
        ("overridden", np.bool_),
        ("gust", np.float64),  # the gust force (N) at t_prev, for chassis_force_w at the same t
    ]
)


_GRIP_WINDOW_MIN_SPEED_MPS = 2.0  # below it the front's direction of travel is ill-defined


@jit
def _friction_seen(patches, road_mu, s, lat, v, g):  # type: ignore[no-untyped-def]
    """The lowest road friction the driver sees: at the front axle and where they look
    (the steering look-ahead)."""
    front = s + g["wheelbase_m"]
    return min(
        road_friction(patches, road_mu, front, lat),
        road_friction(patches, road_mu, front + _lookahead_m(v, g), lat),
    )


@jit
def driver_step(
    params,
    profile,
    knots,
    throttles,
    brakes,
    steers,
    gusts,  # type: ignore[no-untyped-def]
    rows,
    patches,
    io,
    t,
    x,
    y,
    yaw,
    v_forward,
    yaw_rate,
    drive_slip,
    front_travel,
    rear_travel,
):
    """One control step (the maths of :meth:`Driver.step`), in place on ``io``.

    params (1,) PARAMS_DTYPE the constants; profile (2, n) the speed profile knots
    (:attr:`SpeedProfile.array`); knots the route curve (:attr:`PathCurve.knots`); the
    four event tables (:attr:`EventSchedule.tables`); rows: the route table of
    :func:`route_project`; patches the friction patches (``Terrain`` table: s start,
    s end, l min, l max, mu); io (1,) IO_DTYPE state in, state and outputs out. Planar
    state: rear-axle x, y (m, w), yaw (rad, CCW from north), forward speed (m/s), yaw
    rate (rad/s, + left), the driven wheels' largest slip ratio, the front and rear
    axles' directions of travel against the car's heading (rad, + left,
    :func:`travel_angle`). Returns False, leaving io untouched, when the route
    projection from the previous s fails: the caller then supplies one (``given``) and
    calls again.
    """
    p = params[0]
    w = io[0]
    if w["given"]:
        s, lat = w["given_s"], w["given_lat"]
        w["given"] = False
    else:
        ok, s, lat, _, _, _ = route_project(rows, p["route_h"], p["route_l"], x, y, w["s"])
        if not ok:
            return False
    sg = p["speed"]
    tg = p["steer"]
    edge_s, curve_l = p["edge_s"], p["curve_l"]

    t_prev = w["t_prev"]
    dt = p["default_dt"] if math.isnan(t_prev) else max(t - t_prev, 0.0)
    w["t_prev"] = t

    v = max(v_forward, 0.0)
    yaw_s, kappa_s = _yaw_kappa_exact(knots, curve_l, s)
    # Grip: the front's steering window half-width and how far the rear slides (0..1).
    half, slide = math.inf, 0.0
    if v > _GRIP_WINDOW_MIN_SPEED_MPS and tg["peak_slip_per_mu_rad"] < math.inf:
        mu = _friction_seen(patches, p["road_mu"], s, lat, v, tg)
        half = tg["grip_use"] * tg["peak_slip_per_mu_rad"] * mu
        slide = min(max(abs(rear_travel) / (tg["rear_peak_slip_per_mu_rad"] * mu) - 1.0, 0.0), 1.0)

    # Longitudinal.
    v_t, a_t = profile_at(profile, t)
    forced, throttle, brake = pedal_override_at(throttles, brakes, t)
    if not forced:  # else the integrator stays frozen
        throttle, brake, w["speed_integ"] = _speed_control(
            v_t, a_t, v_forward, w["speed_integ"], dt, sg
        )
        tc0 = sg["tc_slip_start"]
        if drive_slip > tc0 and throttle > 0.0:
            throttle *= max(0.0, 1.0 - (drive_slip - tc0) / sg["tc_slip_band"])
        throttle *= 1.0 - slide  # off the throttle while the rear slides

    # Lateral.
    w["s"] = s
    head_err = wrap_angle(yaw_s - yaw)
    kappa_ff = _yaw_kappa_exact(knots, curve_l, s + tg["preview_s"] * max(v_forward, 0.0))[1]
    if abs(lat) < tg["integ_max_offset_m"] and v > 1.0:
        lim = tg["integ_limit_rad"] / tg["ki_lat"] if tg["ki_lat"] > 0.0 else 0.0
        w["lat_integ"] = min(max(w["lat_integ"] + lat * dt, -lim), lim)
    delta = (
        _steer_feedforward(kappa_ff, v, tg)
        + _steer_feedback(lat, head_err, v, tg)
        - tg["ki_lat"] * w["lat_integ"]
        - tg["yaw_rate_damping_s"] * (yaw_rate - v * kappa_s)
    )
    max_steer = tg["max_steer_rad"]
    if half < math.inf:
        # In a slide the front's grip goes to stopping the rotation: its slip angle set
        # against the yaw-rate error (countersteer), blended in as the rear slides.
        r_err = v * kappa_s - yaw_rate
        catch = front_travel + min(max(tg["slide_yaw_gain_s"] * r_err, -half), half)
        delta += slide * (catch - delta)
        delta = min(max(delta, front_travel - half), front_travel + half)
    delta = min(max(delta, -max_steer), max_steer)
    w["steer_ctrl"] = rate_limit(w["steer_ctrl"], delta, tg["max_rate_rad_s"], dt)
    pulse = pulse_sum(steers, t, edge_s)
    steer = w["steer_ctrl"] + pulse
    steer = min(max(steer, -max_steer), max_steer)

    w["throttle"], w["brake"], w["steer"], w["pulse"] = throttle, brake, steer, pulse
    w["v_target"], w["v_forward"], w["lateral"] = v_t, v_forward, lat
    w["head_err"], w["overridden"] = head_err, forced
    w["gust"] = pulse_sum(gusts, t, edge_s)
    return True


@jit
def driver_commands(
    params,
    profile,
    knots,
    throttles,
    brakes,
    steers,  # type: ignore[no-untyped-def]
    gusts,
    rows,
    patches,
    io,
    t,
    C_m_w,
    v_w,
    omega_wm_m,
    p_w,
    slip_ratio,
):
    """:func:`driver_step` from the chassis truth (the arrays of a ChassisState):
    forward speed along y_m, yaw rate about the world vertical, heading from C_m_w, the
    rear (driven) wheels' slip, the front axle's direction of travel. Returns (ok,
    throttle, brake, steer, gust)."""
    c01, c11, c21 = C_m_w[0, 1], C_m_w[1, 1], C_m_w[2, 1]
    v_forward = v_w[0] * c01 + v_w[1] * c11 + v_w[2] * c21
    yaw_rate = C_m_w[2, 0] * omega_wm_m[0] + c21 * omega_wm_m[1] + C_m_w[2, 2] * omega_wm_m[2]
    ok = driver_step(
        params,
        profile,
        knots,
        throttles,
        brakes,
        steers,
        gusts,
        rows,
        patches,
        io,
        t,
        p_w[0],
        p_w[1],
        math.atan2(-c01, c11),
        v_forward,
        yaw_rate,
        max(slip_ratio[3], slip_ratio[2]),
        travel_angle(C_m_w, v_w, omega_wm_m, params[0]["steer"]["wheelbase_m"]),
        travel_angle(C_m_w, v_w, omega_wm_m, 0.0),
    )
    w = io[0]
    return ok, w["throttle"], w["brake"], w["steer"], w["gust"]


# -- the stateful shell -----------------------------------------------------------------


def gains_from_params(params: VehicleParams) -> tuple[SpeedGains, SteerGains]:
    """Controller settings matched to a vehicle: pedal authorities, resistance,
    wheelbase, steering limits."""
    m = params.mass
    r = params.wheel_radius
    speed = SpeedGains(
        # Rear-wheel drive: two driven wheels; four brakes.
        accel_full_throttle_mps2=2.0 * params.max_drive_torque / (r * m),
        power_per_mass_w_kg=params.max_power / m,
        decel_full_brake_mps2=2.0
        * (params.brake_torque_front + params.brake_torque_rear)
        / (r * m),
        rolling_mps2=params.rolling_resistance * G0,
        aero_per_m=0.5 * params.air_density * params.drag_area / m,
    )
    steer = SteerGains(
        wheelbase_m=params.wheelbase,
        max_steer_rad=params.max_steer,
        # Measured, not derived: the PyBullet car with the default VehicleParams on dry
        # road (mu 0.9) ran 0.40 m wide in a 100 m radius turn at 15 m/s (2.25 m/s^2)
        # without it; 0.0048 rad missing steer / 2.25 m/s^2.
        understeer_rad_per_mps2=UNDERSTEER_DEFAULT_RAD_PER_MPS2,
        peak_slip_per_mu_rad=peak_slip_angle(params, static_loads(params)[0], 1.0),
        rear_peak_slip_per_mu_rad=peak_slip_angle(params, static_loads(params)[2], 1.0, wheel=2),
    )
    return speed, steer


@dataclass(slots=True)
class DriverState:
    """What the driver remembers between steps."""

    s_m: float = 0.0  # route distance of the rear axle at the last step
    speed_integ_m: float = 0.0
    lat_integ_ms: float = 0.0
    steer_rad: float = 0.0  # controller steering after the rate limit (without pulses)
    t_prev: float | None = None


@dataclass(slots=True)
class DriverOutput:
    """Everything one step decided, for logging and tests (SI units)."""

    throttle: float = 0.0
    brake: float = 0.0
    steer_rad: float = 0.0  # total road-wheel angle commanded, + left
    steer_pulse_rad: float = 0.0  # the part of it added by steer events
    v_target: float = 0.0
    v_forward: float = 0.0
    s_m: float = 0.0
    lateral_m: float = 0.0
    heading_err_rad: float = 0.0
    overridden: bool = False


def _driver_params(
    route: RoutePath,
    curve: PathCurve,
    schedule: EventSchedule,
    speed_gains: SpeedGains,
    steer_gains: SteerGains,
    default_dt: float,
    road_mu: float,
) -> np.ndarray:
    """The constants record of :func:`driver_step` (PARAMS_DTYPE), read-only."""
    params = np.zeros(1, PARAMS_DTYPE)
    p = params[0]
    p["speed"], p["steer"] = speed_gains.record[0], steer_gains.record[0]
    p["default_dt"], p["edge_s"] = default_dt, schedule.edge_s
    p["route_h"], p["route_l"] = route.spacing_m, route.length_m
    p["curve_l"] = curve.length_m
    p["road_mu"] = road_mu
    params.flags.writeable = False
    return params


@dataclass(frozen=True, slots=True, eq=False)
class Driver:
    """Follows the route and the speed profile; applies the scheduled events.

    Call :meth:`commands` once per physics step with increasing t (s; t < 0 during
    settling, when the brake is held), and :meth:`chassis_force_w` for the gust force.
    Each step is one call of the compiled :func:`driver_step` on the constant table
    built here from the fields (frozen: they cannot drift from it) and the working
    array holding the state; :attr:`state` and :attr:`last` read it back.
    """

    route: RoutePath
    curve: PathCurve
    profile: SpeedProfile
    schedule: EventSchedule
    speed_gains: SpeedGains = SpeedGains()
    steer_gains: SteerGains = SteerGains()
    default_dt: float = 1.0 / 400.0
    # The road's friction as the driver sees it (the grip window): outside the patches,
    # and the patches' table (road_kernels.friction_patch_table)
    road_mu: float = 0.9
    patches: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    _tables: tuple = field(init=False, repr=False, compare=False)  # the kernels' constants
    _io: np.ndarray = field(init=False, repr=False, compare=False)
    _gust: list = field(init=False, repr=False, compare=False)  # [t, N] of the last step

    def __post_init__(self) -> None:
        params = _driver_params(
            self.route,
            self.curve,
            self.schedule,
            self.speed_gains,
            self.steer_gains,
            self.default_dt,
            self.road_mu,
        )
        patches = np.ascontiguousarray(self.patches, dtype=float).reshape(-1, 5)
        tables = (self.profile.array, self.curve.knots, *self.schedule.tables, self.route.table)
        object.__setattr__(self, "_tables", (params, *tables, patches))
        object.__setattr__(self, "_io", np.zeros(1, IO_DTYPE))
        object.__setattr__(self, "_gust", [math.nan, 0.0])
        self.reset()

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        route_path: RoutePath,
        params: VehicleParams | None = None,
        speed_gains: SpeedGains | None = None,
        steer_gains: SteerGains | None = None,
        seed: int | None = None,
    ) -> Driver:
        """The scenario's driver: this ideal one with ``driver.model = "ideal"`` and no
        wind; otherwise a :class:`vehiclesim.physics.human_driver.HumanDriver` around it
        (a person's perception and action, the wind's side force). ``seed``: the run's
        seed (a campaign trial's), which the person and the wind draw from unless the
        scenario fixes ``driver.seed`` / ``wind.seed``; None: the scenario's seed."""
        sg, tg = gains_from_params(params if params is not None else VehicleParams())
        if scenario.chassis_control.traction_control != "driver":
            # The car's own traction control (or none) replaces the driver's throttle fade.
            sg = dataclasses.replace(sg, tc_slip_start=math.inf)
        human = scenario.driver.model == "human"
        if human:
            from vehiclesim.physics.human_driver import human_params

            hp = human_params(scenario.driver)
            # the person's look-ahead and speed-loop gain (the integral kept in proportion)
            tg = dataclasses.replace(tg, lookahead_time_s=hp.preview_time_s)
            sg = dataclasses.replace(sg, kp=hp.speed_gain, ki=sg.ki * hp.speed_gain / sg.kp)
        driver = cls(
            route=route_path,
            curve=PathCurve.from_route(scenario.route, float(route_path.yaw(0.0))),
            profile=SpeedProfile.from_points(scenario.speed_profile),
            schedule=EventSchedule.from_events(scenario.events),
            speed_gains=speed_gains if speed_gains is not None else sg,
            steer_gains=steer_gains if steer_gains is not None else tg,
            default_dt=1.0 / scenario.physics.rate_hz,
            road_mu=scenario.terrain.mu,
            patches=friction_patch_table(scenario.terrain.patches),
        )
        if not (human or scenario.wind.any):
            return driver
        return _wrapped(driver, scenario, hp if human else None, seed)

    def reset(self) -> None:
        io = self._io
        io[:] = np.zeros(1, IO_DTYPE)
        io["t_prev"] = math.nan
        self._gust[0], self._gust[1] = math.nan, 0.0

    @property
    def state(self) -> DriverState:
        """A copy of what the driver remembers between steps."""
        w = self._io[0]
        t_prev = float(w["t_prev"])
        return DriverState(
            float(w["s"]),
            float(w["speed_integ"]),
            float(w["lat_integ"]),
            float(w["steer_ctrl"]),
            None if math.isnan(t_prev) else t_prev,
        )

    @property
    def last(self) -> DriverOutput:
        """What the last step decided (a copy)."""
        w = self._io[0]
        return DriverOutput(
            float(w["throttle"]),
            float(w["brake"]),
            float(w["steer"]),
            float(w["pulse"]),
            float(w["v_target"]),
            float(w["v_forward"]),
            float(w["s"]),
            float(w["lateral"]),
            float(w["head_err"]),
            bool(w["overridden"]),
        )

    def _give_projection(self, x: float, y: float) -> None:
        """The general route projection for the next step, when Newton from the
        previous s failed."""
        s, lat = self.route.project(np.array((x, y)))
        w = self._io[0]
        w["given"], w["given_s"], w["given_lat"] = True, s, lat

    def step(
        self,
        t: float,
        x: float,
        y: float,
        yaw: float,
        v_forward: float,
        yaw_rate: float = 0.0,
        drive_slip: float = 0.0,
        front_travel: float = 0.0,
        rear_travel: float = 0.0,
    ) -> DriverOutput:
        """One control step from a planar state: rear-axle position x, y (m, w), yaw
        (rad, CCW from north), forward speed (m/s), yaw rate (rad/s, + left), the
        largest slip ratio of the driven wheels (for the traction control), and the
        front and rear axles' directions of travel against the heading (rad, + left;
        for the grip window and the slide, :func:`travel_angle`)."""
        args = (
            *self._tables,
            self._io,
            float(t),
            float(x),
            float(y),
            float(yaw),
            float(v_forward),
            float(yaw_rate),
            float(drive_slip),
            float(front_travel),
            float(rear_travel),
        )
        if not driver_step(*args):
            self._give_projection(x, y)
            driver_step(*args)
        self._gust[0], self._gust[1] = float(t), float(self._io[0]["gust"])
        return self.last

    def commands(self, t: float, chassis: ChassisState) -> Commands:
        """Pedals and steering for this physics step from the chassis truth."""
        args = (
            *self._tables,
            self._io,
            t,
            chassis.C_m_w,
            chassis.v_w,
            chassis.omega_wm_m,
            chassis.p_w,
            chassis.wheels.slip_ratio,
        )
        ok, throttle, brake, steer, gust = driver_commands(*args)
        if not ok:
            p = chassis.p_w
            self._give_projection(float(p[0]), float(p[1]))
            ok, throttle, brake, steer, gust = driver_commands(*args)
        self._gust[0], self._gust[1] = t, gust
        return Commands(throttle, brake, steer)

    def chassis_force_w(self, t: float, chassis: ChassisState) -> np.ndarray:
        """Gust force on the chassis, world frame, N, shape (3,): horizontal, along the
        car's right axis (+ magnitude pushes to the right)."""
        t_last, f = self._gust
        if t_last != t:  # not the time of the last step
            f = pulse_sum(self.schedule.tables[3], float(t), self.schedule.edge_s)
        if f == 0.0:
            return np.zeros(3)
        C = chassis.C_m_w
        rx, ry = float(C[0, 0]), float(C[1, 0])
        n = math.hypot(rx, ry)
        if n < 1e-6:
            return np.zeros(3)
        return np.array((f * rx / n, f * ry / n, 0.0))


def _wrapped(driver: Driver, scenario: Scenario, hp: object, seed: int | None) -> Driver:
    """``driver`` inside a HumanDriver with the scenario's person (``hp``, or None) and
    wind, each drawing from its own generator: ``driver.seed`` / ``wind.seed`` or the
    run's ``seed`` (None: the scenario's), keyed apart from every other consumer of it."""
    from vehiclesim.physics.human_driver import HumanDriver
    from vehiclesim.physics.wind import CrosswindTurbulence

    d, w = scenario.driver, scenario.wind
    dt = 1.0 / scenario.physics.rate_hz
    run_seed = scenario.seed if seed is None else int(seed)
    driver_seed = run_seed if d.seed is None else d.seed
    wind_seed = run_seed if w.seed is None else w.seed
    rng = np.random.default_rng(np.random.SeedSequence(driver_seed, spawn_key=(_DRIVER_KEY,)))
    wind = (
        CrosswindTurbulence(
            w, np.random.default_rng(np.random.SeedSequence(wind_seed, spawn_key=(_WIND_KEY,))), dt
        )
        if w.any
        else None
    )
    return HumanDriver(driver, hp, wind, rng, dt)  # type: ignore[arg-type, return-value]


# spawn keys of the driver's and the wind's generators (apart from SeedSequence.spawn's
# children, which count from 0)
_DRIVER_KEY, _WIND_KEY = 0x4452, 0x5749
