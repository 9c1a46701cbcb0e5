"""The driver's settings and pure control laws: speed (pedals from an acceleration
demand, PI on the speed error) and path (curvature feedforward, look-ahead feedback), as
compiled float kernels over the settings' structured records, each with a Python
wrapper that takes the settings dataclass. :mod:`vehiclesim.physics.driver` composes them
into one control step; its docstring gives the control design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from compiled import jit, record_dtype

_TWO_PI = 2.0 * math.pi


def _record(obj: object) -> np.ndarray:
    """A read-only 1-element structured array of the fields of the dataclass obj (dtype
    ``compiled.record_dtype``); kernels take ``record[0]`` and read ``g["kp"]``."""
    dt = record_dtype(type(obj))
    rec = np.array([tuple(getattr(obj, n) for n in dt.names)], dtype=dt)
    rec.flags.writeable = False
    return rec


# -- gains ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpeedGains:
    """Longitudinal controller settings (accelerations in m/s^2 along the road).

    The pedal authorities say what a full pedal does on a dry level road: they turn an
    acceleration demand into a pedal fraction and come from the vehicle's parameters.
    ``record``: the settings as a structured record, for the kernels.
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

    @property
    def record(self) -> np.ndarray:
        """The settings as a read-only 1-element structured array (a fresh copy)."""
        return _record(self)


@dataclass(frozen=True, slots=True)
class SteerGains:
    """Lateral controller settings (angles are road-wheel angles, rad).
    ``record``: the settings as a structured record, for the kernels."""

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
    # Grip window: the front tyres' peak slip angle per unit of road friction (rad; the
    # magic formula's peak slip is proportional to mu) and the share of it a driver uses.
    # inf: no window.
    peak_slip_per_mu_rad: float = math.inf
    grip_use: float = 1.0
    # Slide: the rear tyres' peak slip angle per unit of friction (beyond it the rear
    # slides), and the front slip angle set per rad/s of yaw-rate error to catch it,
    # about the yaw inertia over the front's moment arm and cornering stiffness (2800 kg
    # m^2 / (1.50 m * 143 kN/rad) = 0.013 s) over a catch in 0.13 s, a person's reaction.
    rear_peak_slip_per_mu_rad: float = math.inf
    slide_yaw_gain_s: float = 0.1

    @property
    def record(self) -> np.ndarray:
        """The settings as a read-only 1-element structured array (a fresh copy)."""
        return _record(self)


# -- pure control laws (kernels take the gains as their ``record[0]``) ------------------


@jit
def _driving_resistance(v, g):  # type: ignore[no-untyped-def]
    av = abs(v)
    roll = g["rolling_mps2"] * min(av / 0.5, 1.0)  # no rolling resistance at rest
    return roll + g["aero_per_m"] * av * av


def driving_resistance(v: float, gains: SpeedGains) -> float:
    """Level-road resistance as a deceleration (m/s^2, >= 0) at forward speed v (m/s)."""
    return _driving_resistance(float(v), gains.record[0])


@jit
def _throttle_authority(v, g):  # type: ignore[no-untyped-def]
    a = g["accel_full_throttle_mps2"]
    av = abs(v)
    if av * a > g["power_per_mass_w_kg"]:
        a = g["power_per_mass_w_kg"] / av
    return a


def throttle_authority(v: float, gains: SpeedGains) -> float:
    """Acceleration (m/s^2) of full throttle at speed v (m/s), resistance aside: the
    torque limit, or the power limit above the speed where they meet."""
    return _throttle_authority(float(v), gains.record[0])


@jit
def _pedals_from_accel(a_cmd, g, v):  # type: ignore[no-untyped-def]
    if a_cmd > 0.0:
        return min(a_cmd / _throttle_authority(v, g), 1.0), 0.0
    a_brake = -a_cmd - g["coast_band_mps2"]
    if a_brake > 0.0:
        return 0.0, min(a_brake / g["decel_full_brake_mps2"], 1.0)
    return 0.0, 0.0


def pedals_from_accel(a_cmd: float, gains: SpeedGains, v: float = 0.0) -> tuple[float, float]:
    """(throttle, brake) in [0, 1] for an acceleration demand a_cmd (m/s^2) that already
    includes the resistance, at speed v (m/s): throttle above 0, brake below
    -coast_band, neither between. Continuous in a_cmd, so a demand hovering near zero
    cannot chatter."""
    return _pedals_from_accel(float(a_cmd), gains.record[0], float(v))


@jit
def _speed_control(v_target, a_target, v, integ, dt, g):  # type: ignore[no-untyped-def]
    if v_target <= 0.0 and a_target <= 0.0 and abs(v) < g["stop_speed_mps"]:
        return 0.0, g["hold_brake"], 0.0
    err = v_target - v
    a_ff = a_target + _driving_resistance(v, g)
    a_raw = a_ff + g["kp"] * err + g["ki"] * integ
    a_cmd = min(max(a_raw, -g["max_decel_mps2"]), g["max_accel_mps2"])
    throttle, brake = _pedals_from_accel(a_cmd, g, v)
    saturated_up = (throttle >= 1.0 or a_raw > g["max_accel_mps2"]) and err > 0.0
    saturated_down = (brake >= 1.0 or a_raw < -g["max_decel_mps2"]) and err < 0.0
    if not (saturated_up or saturated_down):
        lim = g["integ_limit_mps2"] / g["ki"] if g["ki"] > 0.0 else 0.0
        integ = min(max(integ + err * dt, -lim), lim)
    return throttle, brake, integ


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
    return _speed_control(
        float(v_target), float(a_target), float(v), float(integ), float(dt), gains.record[0]
    )


@jit
def _lookahead_m(v, g):  # type: ignore[no-untyped-def]
    return max(g["lookahead_min_m"], g["lookahead_time_s"] * abs(v))


def lookahead_m(v: float, gains: SteerGains) -> float:
    """Speed-scheduled look-ahead distance (m) at forward speed v (m/s)."""
    return _lookahead_m(float(v), gains.record[0])


@jit
def _steer_feedforward(kappa, v, g):  # type: ignore[no-untyped-def]
    return math.atan(g["wheelbase_m"] * kappa) + g["understeer_rad_per_mps2"] * v * v * kappa


def steer_feedforward(kappa: float, v: float, gains: SteerGains) -> float:
    """Road-wheel angle (rad, + left) that holds path curvature kappa (1/m, + left) at
    speed v: Ackermann ``atan(L kappa)`` plus the understeer allowance ``K_us v^2 kappa``."""
    return _steer_feedforward(float(kappa), float(v), gains.record[0])


@jit
def _steer_feedback(lateral_m, heading_err_rad, v, g):  # type: ignore[no-untyped-def]
    ld = _lookahead_m(v, g)
    k_e = g["wheelbase_m"] / (ld * ld)
    k_psi = 2.0 * g["zeta"] * g["wheelbase_m"] / ld
    return k_psi * heading_err_rad - k_e * lateral_m


def steer_feedback(lateral_m: float, heading_err_rad: float, v: float, gains: SteerGains) -> float:
    """Feedback road-wheel angle (rad, + left) for a lateral offset (m, + left of the
    route) and a heading error (rad, route yaw minus car yaw, + when the route turns
    left of the car)."""
    return _steer_feedback(float(lateral_m), float(heading_err_rad), float(v), gains.record[0])


@jit
def rate_limit(previous, target, max_rate, dt):  # type: ignore[no-untyped-def]
    """Move from previous towards target by at most max_rate * dt."""
    step = max_rate * dt
    return min(max(target, previous - step), previous + step)


@jit
def wrap_angle(a):  # type: ignore[no-untyped-def]
    """Angle wrapped to [-pi, pi), rad."""
    return (a + math.pi) % _TWO_PI - math.pi


@jit
def travel_angle(C_m_w, v_w, omega_wm_m, ahead_m):  # type: ignore[no-untyped-def]
    """The direction of travel against the car's heading (rad, + left) of the point
    ``ahead_m`` in front of the rear axle, from the rear axle's velocity ``v_w``
    (world) and the body rate ``omega_wm_m``: ``atan2(omega_z d - v_x, v_y)`` in m (x
    right, y forward). At the rear axle (d = 0) it is the rear's side slip; at the front
    axle (d = L) in a turn without tyre slip, the bicycle's steering angle."""
    v_right = v_w[0] * C_m_w[0, 0] + v_w[1] * C_m_w[1, 0] + v_w[2] * C_m_w[2, 0]
    v_fwd = v_w[0] * C_m_w[0, 1] + v_w[1] * C_m_w[1, 1] + v_w[2] * C_m_w[2, 1]
    return math.atan2(omega_wm_m[2] * ahead_m - v_right, v_fwd)
