"""The driver's control step as compiled kernels: :func:`driver_step` (one step from the
car's pose and motion) and :func:`driver_commands` (the same from a chassis truth), in
place on the driver's working record.

The laws they combine (speed and steering control, rate limits, the travel angle) are in
:mod:`vehiclesim.physics.driver_laws`; the stateful shell that builds the constants and
calls them once per physics step is :class:`vehiclesim.physics.driver.Driver`, whose
docstring describes the control (speed, path, grip, events).
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit, record_dtype
from vehiclesim.physics.driver_events import pedal_override_at, pulse_sum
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
from vehiclesim.physics.road_kernels import road_friction
from vehiclesim.physics.route import _yaw_kappa_exact, route_project
from vehiclesim.physics.speed_profile import profile_at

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
