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

Events (``scenario.events``)
    ``throttle`` / ``brake`` replace the controller's pedals with the given fraction for
    the event's duration (the other pedal released, the integrator frozen); ``steer``
    adds a road-wheel angle pulse (deg, + left) with raised-cosine edges, after the rate
    limiter, so it reaches the wheels as scripted; ``gust`` is a lateral force on the
    chassis (N, + to the right of the car) with the same smooth edges, returned by
    :meth:`Driver.chassis_force_w`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from vehiclesim.route import RoutePath, curvature_breakpoints
from vehiclesim.scenario import DriverEvent, Route, Scenario, SpeedPoint
from vehiclesim.truth_types import ChassisState
from vehiclesim.vehicle import Commands, VehicleParams

G = 9.80665  # m/s^2, only for the resistance feedforward
_TWO_PI = 2.0 * math.pi
UNDERSTEER_DEFAULT_RAD_PER_MPS2 = 0.0021  # see gains_from_params


# -- speed profile ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """Knots of a piecewise-linear speed profile: times ``t_s`` (s, strictly increasing)
    and speeds ``v_mps`` (m/s). Constant before the first and after the last knot."""

    t_s: tuple[float, ...]
    v_mps: tuple[float, ...]

    @classmethod
    def from_points(cls, points: Sequence[SpeedPoint]) -> SpeedProfile:
        return cls(tuple(p.t_s for p in points), tuple(p.speed_mps for p in points))


def _knot_index(profile: SpeedProfile, t: float) -> int:
    """Index i of the piece [t_i, t_i+1] holding t; -1 before, len-1 after the knots."""
    return bisect.bisect_right(profile.t_s, t) - 1


def speed_target(profile: SpeedProfile, t: float | np.ndarray) -> float | np.ndarray:
    """Target speed (m/s) at time t (s); vectorised for an ndarray of times."""
    if isinstance(t, np.ndarray):
        return np.interp(t, profile.t_s, profile.v_mps)
    i = _knot_index(profile, t)
    if i < 0:
        return profile.v_mps[0]
    if i >= len(profile.t_s) - 1:
        return profile.v_mps[-1]
    t0, t1 = profile.t_s[i], profile.t_s[i + 1]
    v0, v1 = profile.v_mps[i], profile.v_mps[i + 1]
    return v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def speed_target_accel(profile: SpeedProfile, t: float) -> float:
    """Slope of the target speed (m/s^2) at time t; 0 outside the knots. At a knot the
    slope of the piece that starts there."""
    i = _knot_index(profile, t)
    if i < 0 or i >= len(profile.t_s) - 1:
        return 0.0
    return (profile.v_mps[i + 1] - profile.v_mps[i]) / (profile.t_s[i + 1] - profile.t_s[i])


def profile_distance(profile: SpeedProfile, t: float | np.ndarray) -> float | np.ndarray:
    """Distance (m) driven by time t when the profile is followed exactly from t_s[0]
    (exact integral of the piecewise-linear speed): used to place patches and bumps."""
    tk = np.asarray(profile.t_s, dtype=float)
    vk = np.asarray(profile.v_mps, dtype=float)
    s_k = np.concatenate(([0.0], np.cumsum(0.5 * (vk[:-1] + vk[1:]) * np.diff(tk))))
    tt = np.asarray(t, dtype=float)
    tc = np.clip(tt, tk[0], tk[-1])
    i = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, max(len(tk) - 2, 0))
    if len(tk) == 1:
        s = vk[0] * (tt - tk[0])
    else:
        dt = tc - tk[i]
        slope = (vk[i + 1] - vk[i]) / (tk[i + 1] - tk[i])
        s = s_k[i] + vk[i] * dt + 0.5 * slope * dt * dt + vk[-1] * np.maximum(tt - tk[-1], 0.0)
    return float(s) if np.ndim(s) == 0 else s


# -- route curvature and heading, scalar -----------------------------------------------


@dataclass(frozen=True, slots=True)
class PathCurve:
    """Scalar (pure Python, ~1 us) curvature and heading of a route, for the per-step
    path: the same piecewise-linear curvature as :class:`RoutePath`
    (:func:`curvature_breakpoints`), whose vectorised queries cost ~10 us per scalar call.
    Beyond the ends the curvature is 0 and the heading constant (straight extensions)."""

    s_k: tuple[float, ...]
    kappa_k: tuple[float, ...]
    dkds: tuple[float, ...]
    yaw_k: tuple[float, ...]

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
        return cls(tuple(s_l), tuple(k_l), tuple(dkds), tuple(yaw_k))

    def _piece(self, s: float) -> int:
        i = bisect.bisect_right(self.s_k, s) - 1
        n = len(self.dkds)
        return 0 if i < 0 else (n - 1 if i >= n else i)

    def curvature(self, s: float) -> float:
        """1/m, + left."""
        if s < 0.0 or s > self.s_k[-1]:
            return 0.0
        i = self._piece(s)
        return self.kappa_k[i] + self.dkds[i] * (s - self.s_k[i])

    def yaw(self, s: float) -> float:
        """Direction of travel, rad, CCW from north (unwrapped)."""
        s = min(max(s, 0.0), self.s_k[-1])
        i = self._piece(s)
        u = s - self.s_k[i]
        return self.yaw_k[i] + u * (self.kappa_k[i] + 0.5 * self.dkds[i] * u)


# -- gains ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpeedGains:
    """Longitudinal controller settings (accelerations in m/s^2 along the road).

    The pedal authorities say what a full pedal does on a dry level road: they turn an
    acceleration demand into a pedal fraction and come from the vehicle's parameters.
    """

    kp: float = 1.5  # (m/s^2) per (m/s)
    ki: float = 0.5  # (m/s^2) per m
    integ_limit_mps2: float = 1.5  # clamp on ki * integral: covers a 15 % grade
    accel_full_throttle_mps2: float = 5.0  # torque-limited, at low speed
    power_per_mass_w_kg: float = 100.0  # above P / (m a_full) full throttle is power-limited
    decel_full_brake_mps2: float = 8.0
    rolling_mps2: float = 0.12  # level-road rolling resistance, as a deceleration
    aero_per_m: float = 2.5e-4  # aero drag deceleration / v^2, 1/m
    coast_band_mps2: float = 0.05  # demands in (-band, 0] use neither pedal
    stop_speed_mps: float = 0.3  # below this with a zero target: hold the brake
    # A driver does not floor it to catch up: the feedback demand is clamped to these.
    max_accel_mps2: float = 2.0
    max_decel_mps2: float = 5.0
    # Traction control: the throttle fades out as the driven wheels' slip ratio rises
    # from tc_slip_start to tc_slip_start + tc_slip_band (a spinning rear axle on ice
    # otherwise throws the car round while the controller catches up after a braking).
    tc_slip_start: float = 0.08
    tc_slip_band: float = 0.12
    hold_brake: float = 0.4  # pedal fraction held at standstill


@dataclass(frozen=True, slots=True)
class SteerGains:
    """Lateral controller settings (angles are road-wheel angles, rad)."""

    wheelbase_m: float = 2.7
    max_steer_rad: float = math.radians(35.0)
    max_rate_rad_s: float = math.radians(30.0)
    understeer_rad_per_mps2: float = 0.0  # K_us: extra steer per lateral acceleration
    lookahead_min_m: float = 6.0
    lookahead_time_s: float = 1.0
    zeta: float = 0.9
    ki_lat: float = 0.004  # rad per (m s): slow removal of a steady offset
    integ_limit_rad: float = math.radians(2.0)
    integ_max_offset_m: float = 0.25  # integrate only this close: no windup in transients
    preview_s: float = 0.15  # curvature feedforward taken this far ahead in time
    yaw_rate_damping_s: float = 0.0  # rad of steer per rad/s of yaw-rate error


# -- pure control laws ------------------------------------------------------------------


def driving_resistance(v: float, gains: SpeedGains) -> float:
    """Level-road resistance as a deceleration (m/s^2, >= 0) at forward speed v (m/s)."""
    av = abs(v)
    roll = gains.rolling_mps2 * min(av / 0.5, 1.0)  # no rolling resistance at rest
    return roll + gains.aero_per_m * av * av


def throttle_authority(v: float, gains: SpeedGains) -> float:
    """Acceleration (m/s^2) of full throttle at speed v (m/s), resistance aside: the
    torque limit, or the power limit above the speed where they meet."""
    a = gains.accel_full_throttle_mps2
    av = abs(v)
    if av * a > gains.power_per_mass_w_kg:
        a = gains.power_per_mass_w_kg / av
    return a


def pedals_from_accel(a_cmd: float, gains: SpeedGains, v: float = 0.0) -> tuple[float, float]:
    """(throttle, brake) in [0, 1] for an acceleration demand a_cmd (m/s^2) that already
    includes the resistance, at speed v (m/s): throttle above 0, brake below
    -coast_band, neither between. Continuous in a_cmd, so a demand hovering near zero
    cannot chatter."""
    if a_cmd > 0.0:
        return min(a_cmd / throttle_authority(v, gains), 1.0), 0.0
    a_brake = -a_cmd - gains.coast_band_mps2
    if a_brake > 0.0:
        return 0.0, min(a_brake / gains.decel_full_brake_mps2, 1.0)
    return 0.0, 0.0


def speed_control(
    v_target: float,
    a_target: float,
    v: float,
    integ: float,
    dt: float,
    gains: SpeedGains,
) -> tuple[float, float, float]:
    """One step of the speed controller.

    v_target, v : target and measured forward speed, m/s
    a_target    : slope of the target, m/s^2 (feedforward)
    integ       : integral of the speed error, m (state)
    dt          : step, s
    Returns ``(throttle, brake, integ_new)``. The demand is clamped to
    [-max_decel, max_accel]. Anti-windup: the integral is clamped and frozen while the
    demand or the pedal it would push further is saturated.
    """
    if v_target <= 0.0 and a_target <= 0.0 and abs(v) < gains.stop_speed_mps:
        return 0.0, gains.hold_brake, 0.0
    err = v_target - v
    a_ff = a_target + driving_resistance(v, gains)
    a_raw = a_ff + gains.kp * err + gains.ki * integ
    a_cmd = min(max(a_raw, -gains.max_decel_mps2), gains.max_accel_mps2)
    throttle, brake = pedals_from_accel(a_cmd, gains, v)
    saturated_up = (throttle >= 1.0 or a_raw > gains.max_accel_mps2) and err > 0.0
    saturated_down = (brake >= 1.0 or a_raw < -gains.max_decel_mps2) and err < 0.0
    if not (saturated_up or saturated_down):
        lim = gains.integ_limit_mps2 / gains.ki if gains.ki > 0.0 else 0.0
        integ = min(max(integ + err * dt, -lim), lim)
    return throttle, brake, integ


def lookahead_m(v: float, gains: SteerGains) -> float:
    """Speed-scheduled look-ahead distance (m) at forward speed v (m/s)."""
    return max(gains.lookahead_min_m, gains.lookahead_time_s * abs(v))


def steer_feedforward(kappa: float, v: float, gains: SteerGains) -> float:
    """Road-wheel angle (rad, + left) that holds path curvature kappa (1/m, + left) at
    speed v: Ackermann ``atan(L kappa)`` plus the understeer allowance ``K_us v^2 kappa``."""
    return math.atan(gains.wheelbase_m * kappa) + gains.understeer_rad_per_mps2 * v * v * kappa


def steer_feedback(lateral_m: float, heading_err_rad: float, v: float, gains: SteerGains) -> float:
    """Feedback road-wheel angle (rad, + left) for a lateral offset (m, + left of the
    route) and a heading error (rad, route yaw minus car yaw, + when the route turns
    left of the car)."""
    ld = lookahead_m(v, gains)
    k_e = gains.wheelbase_m / (ld * ld)
    k_psi = 2.0 * gains.zeta * gains.wheelbase_m / ld
    return k_psi * heading_err_rad - k_e * lateral_m


def rate_limit(previous: float, target: float, max_rate: float, dt: float) -> float:
    """Move from previous towards target by at most max_rate * dt."""
    step = max_rate * dt
    return min(max(target, previous - step), previous + step)


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi), rad."""
    return (a + math.pi) % _TWO_PI - math.pi


def pulse_shape(t: float, t0: float, duration: float, edge_s: float) -> float:
    """Smooth pulse in [0, 1]: 0 outside [t0, t0 + duration], raised-cosine ramps of
    ``edge_s`` (clipped to half the duration) at both ends, 1 between."""
    u = t - t0
    if u <= 0.0 or u >= duration:
        return 0.0
    edge = min(edge_s, 0.5 * duration)
    if edge <= 0.0:
        return 1.0
    d = min(u, duration - u)
    if d >= edge:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * d / edge)


# -- events -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class EventSchedule:
    """The scenario's events split by kind, as (t0, duration, magnitude) float tuples
    sorted by start (steer magnitudes converted to rad)."""

    throttle: tuple[tuple[float, float, float], ...] = ()
    brake: tuple[tuple[float, float, float], ...] = ()
    steer: tuple[tuple[float, float, float], ...] = ()
    gust: tuple[tuple[float, float, float], ...] = ()
    edge_s: float = 0.3  # raised-cosine edge of steer pulses and gusts

    @classmethod
    def from_events(cls, events: Sequence[DriverEvent], edge_s: float = 0.3) -> EventSchedule:
        def pick(kind: str, scale: float = 1.0) -> tuple[tuple[float, float, float], ...]:
            rows = [(e.t_s, e.duration_s, e.magnitude * scale) for e in events if e.kind == kind]
            return tuple(sorted(rows))

        return cls(pick("throttle"), pick("brake"), pick("steer", math.pi / 180.0), pick("gust"),
                   edge_s)


def pedal_override(schedule: EventSchedule, t: float) -> tuple[float, float] | None:
    """(throttle, brake) forced by a throttle or brake event active at t, else None.
    When both kinds overlap, the brake wins (and the throttle is released)."""
    for t0, dur, mag in schedule.brake:
        if t0 <= t < t0 + dur:
            return 0.0, mag
    for t0, dur, mag in schedule.throttle:
        if t0 <= t < t0 + dur:
            return mag, 0.0
    return None


def _pulse_sum(rows: tuple[tuple[float, float, float], ...], t: float, edge_s: float) -> float:
    total = 0.0
    for t0, dur, mag in rows:
        if t0 < t < t0 + dur:
            total += mag * pulse_shape(t, t0, dur, edge_s)
    return total


def steer_pulse(schedule: EventSchedule, t: float) -> float:
    """Road-wheel angle added by steer events at t, rad (+ left)."""
    return _pulse_sum(schedule.steer, t, schedule.edge_s)


def gust_force(schedule: EventSchedule, t: float) -> float:
    """Lateral gust force at t, N (+ to the right of the car)."""
    return _pulse_sum(schedule.gust, t, schedule.edge_s)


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
        decel_full_brake_mps2=2.0 * (params.brake_torque_front + params.brake_torque_rear)
        / (r * m),
        rolling_mps2=params.rolling_resistance * G,
        aero_per_m=0.5 * params.air_density * params.drag_area / m,
    )
    steer = SteerGains(
        wheelbase_m=params.wheelbase,
        max_steer_rad=params.max_steer,
        # Measured, not derived: the PyBullet car with the default VehicleParams on dry
        # road (mu 0.9) ran 0.40 m wide in a 100 m radius turn at 15 m/s (2.25 m/s^2)
        # without it; 0.0048 rad missing steer / 2.25 m/s^2.
        understeer_rad_per_mps2=UNDERSTEER_DEFAULT_RAD_PER_MPS2,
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


@dataclass(slots=True)
class Driver:
    """Follows the route and the speed profile; applies the scheduled events.

    Call :meth:`commands` once per physics step with increasing t (s; t < 0 during
    settling, when the brake is held), and :meth:`chassis_force_w` for the gust force.
    """

    route: RoutePath
    curve: PathCurve
    profile: SpeedProfile
    schedule: EventSchedule
    speed_gains: SpeedGains = SpeedGains()
    steer_gains: SteerGains = SteerGains()
    default_dt: float = 1.0 / 400.0
    state: DriverState = field(default_factory=DriverState)
    last: DriverOutput = field(default_factory=DriverOutput)

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        route_path: RoutePath,
        params: VehicleParams | None = None,
        speed_gains: SpeedGains | None = None,
        steer_gains: SteerGains | None = None,
    ) -> Driver:
        sg, tg = gains_from_params(params if params is not None else VehicleParams())
        return cls(
            route=route_path,
            curve=PathCurve.from_route(scenario.route, float(route_path.yaw(0.0))),
            profile=SpeedProfile.from_points(scenario.speed_profile),
            schedule=EventSchedule.from_events(scenario.events),
            speed_gains=speed_gains if speed_gains is not None else sg,
            steer_gains=steer_gains if steer_gains is not None else tg,
            default_dt=1.0 / scenario.physics.rate_hz,
        )

    def reset(self) -> None:
        self.state = DriverState()

    def step(
        self,
        t: float,
        x: float,
        y: float,
        yaw: float,
        v_forward: float,
        yaw_rate: float = 0.0,
        drive_slip: float = 0.0,
    ) -> DriverOutput:
        """One control step from a planar state: rear-axle position x, y (m, w), yaw
        (rad, CCW from north), forward speed (m/s), yaw rate (rad/s, + left), and the
        largest slip ratio of the driven wheels (for the traction control)."""
        st = self.state
        dt = self.default_dt if st.t_prev is None else max(t - st.t_prev, 0.0)
        st.t_prev = t
        sg, tg = self.speed_gains, self.steer_gains

        # Longitudinal.
        v_t = speed_target(self.profile, t)
        a_t = speed_target_accel(self.profile, t)
        forced = pedal_override(self.schedule, t)
        if forced is None:
            throttle, brake, st.speed_integ_m = speed_control(
                v_t, a_t, v_forward, st.speed_integ_m, dt, sg
            )
            if drive_slip > sg.tc_slip_start and throttle > 0.0:
                throttle *= max(0.0, 1.0 - (drive_slip - sg.tc_slip_start) / sg.tc_slip_band)
        else:
            throttle, brake = forced  # the integrator stays frozen

        # Lateral.
        proj = self.route.project_xy(x, y, st.s_m)
        s, lat = proj if proj is not None else self.route.project(np.array((x, y)))
        st.s_m = s
        curve = self.curve
        head_err = wrap_angle(curve.yaw(s) - yaw)
        kappa_ff = curve.curvature(s + tg.preview_s * max(v_forward, 0.0))
        v = max(v_forward, 0.0)
        if abs(lat) < tg.integ_max_offset_m and v > 1.0:
            lim = tg.integ_limit_rad / tg.ki_lat if tg.ki_lat > 0.0 else 0.0
            st.lat_integ_ms = min(max(st.lat_integ_ms + lat * dt, -lim), lim)
        delta = (
            steer_feedforward(kappa_ff, v, tg)
            + steer_feedback(lat, head_err, v, tg)
            - tg.ki_lat * st.lat_integ_ms
            - tg.yaw_rate_damping_s * (yaw_rate - v * curve.curvature(s))
        )
        delta = min(max(delta, -tg.max_steer_rad), tg.max_steer_rad)
        st.steer_rad = rate_limit(st.steer_rad, delta, tg.max_rate_rad_s, dt)
        pulse = steer_pulse(self.schedule, t)
        steer = st.steer_rad + pulse
        steer = min(max(steer, -tg.max_steer_rad), tg.max_steer_rad)

        out = self.last
        out.throttle, out.brake, out.steer_rad, out.steer_pulse_rad = throttle, brake, steer, pulse
        out.v_target, out.v_forward, out.s_m, out.lateral_m = v_t, v_forward, s, lat
        out.heading_err_rad, out.overridden = head_err, forced is not None
        return out

    def commands(self, t: float, chassis: ChassisState) -> Commands:
        """Pedals and steering for this physics step from the chassis truth."""
        # tolist(): Python floats, several times cheaper than numpy scalar indexing.
        (_, c01, _), (_, c11, _), (c20, c21, c22) = chassis.C_m_w.tolist()
        ve, vn, vu = chassis.v_w.tolist()
        wx, wy, wz = chassis.omega_wm_m.tolist()
        x, y, _ = chassis.p_w.tolist()
        v_forward = ve * c01 + vn * c11 + vu * c21  # along y_m
        yaw_rate = c20 * wx + c21 * wy + c22 * wz  # about the world vertical
        _, _, sr_rl, sr_rr = chassis.wheels.slip_ratio.tolist()  # rear-wheel drive
        out = self.step(
            t, x, y, math.atan2(-c01, c11), v_forward, yaw_rate, max(sr_rr, sr_rl)
        )
        return Commands(throttle=out.throttle, brake=out.brake, steer=out.steer_rad)

    def chassis_force_w(self, t: float, chassis: ChassisState) -> np.ndarray:
        """Gust force on the chassis, world frame, N, shape (3,): horizontal, along the
        car's right axis (+ magnitude pushes to the right)."""
        f = gust_force(self.schedule, t)
        if f == 0.0:
            return np.zeros(3)
        C = chassis.C_m_w
        rx, ry = float(C[0, 0]), float(C[1, 0])
        n = math.hypot(rx, ry)
        if n < 1e-6:
            return np.zeros(3)
        return np.array((f * rx / n, f * ry / n, 0.0))
