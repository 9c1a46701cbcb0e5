"""The physics step of the car with its realism switched on: unsprung wheels, pedal
actuators, anti-lock brakes, traction control and the powertrain (one compiled kernel
per step).

:class:`vehiclesim.physics.simulation.PhysicsSim` takes this path when a scenario asks
for any of ``vehicle.unsprung_mass_kg > 0``, pedal rate limits, ``chassis_control.abs``,
a traction control other than the driver's ("system", "off") or ``powertrain.enabled``;
otherwise it keeps the
massless-wheel step of :func:`vehiclesim.physics.massless_step.wheels_step`, so the
defaults reproduce the earlier runs bit for bit.

Per step, :func:`car_step`: hardpoints and their accelerations (from the last step's
velocities), the terrain ray casts, the controllers
(:func:`vehiclesim.physics.brake_control.control_step`) on the wheel speeds of the last
step, the drive torque of the rear wheels (:func:`vehiclesim.physics.wheel_kernels._drive_torque`,
open differential; with the powertrain that map is the driver's demand, which
:func:`vehiclesim.physics.powertrain.powertrain_step` delivers through the gearbox), the
wheels and corners (:func:`vehiclesim.physics.unsprung.wheel_step_ext`), drag, the
wrench about the CoM and the engine mounts' vibration
(:func:`vehiclesim.physics.engine_mounts.mount_wrench`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from compiled import jit
from vehiclesim.physics.brake_control import (
    ControlSettings,
    control_step,
    initial_state,
)
from vehiclesim.physics.chassis_kernels import wrench_about_com
from vehiclesim.physics.engine_mounts import mount_wrench
from vehiclesim.physics.massless_step import hardpoint_rays
from vehiclesim.physics.powertrain import (
    PT_PARAMS_VIEW,
    PT_STATE_VIEW,
    PowertrainParams,
    params_record,
    powertrain_step,
)
from vehiclesim.physics.powertrain import initial_state as initial_powertrain
from vehiclesim.physics.unsprung import (
    CORNER_OUT_DTYPE,
    corner_table,
    initial_corners,
    sprung_body,
    unsprung_ray_length,
    wheel_step_ext,
)
from vehiclesim.physics.vehicle import WHEEL_OUT_DTYPE, VehicleParams, ray_length
from vehiclesim.physics.wheel_kernels import _drive_torque, drag_force_w
from vehiclesim.scenario import Scenario

_F8 = np.float64
A_FWD_MAX_MPS2 = 15.0  # m/s^2, the range of the ESC's forward acceleration reading
EXT_DTYPE = np.dtype(
    [
        ("wheel", WHEEL_OUT_DTYPE),
        ("corner", CORNER_OUT_DTYPE),
        ("hp", _F8, (4, 3)),
        ("v_hp", _F8, (4, 3)),
        ("apply", _F8, (5, 6)),
        ("wrench", _F8, 6),
        ("throttle", _F8),  # applied after the actuator and the traction control
        ("brake_torque", _F8, 4),  # N m per wheel after the ABS
    ]
)


def vehicle_params(scenario: Scenario, params: VehicleParams) -> VehicleParams:
    """``params`` with the scenario's jounce-bumper fields where they are set."""
    v = scenario.vehicle
    changes = {
        name: value
        for name, value in (
            ("bump_travel", v.bump_travel_m),
            ("bump_stop_rate", v.bump_stop_rate_n_per_m),
            ("bump_stop_progression", v.bump_stop_progression_m),
        )
        if value is not None
    }
    return dataclasses.replace(params, **changes) if changes else params


def wants_extended(scenario: Scenario) -> bool:
    """Whether the scenario needs this step (any realism switch away from its default)."""
    v, c = scenario.vehicle, scenario.chassis_control
    return (
        v.unsprung_mass_kg > 0.0
        or v.throttle_rate_per_s > 0.0
        or v.brake_rate_per_s > 0.0
        or c.abs
        or c.traction_control != "driver"
        or scenario.powertrain.enabled
    )


class ExtendedCar:
    """The extra state and tables of the extended step for one car."""

    def __init__(self, scenario: Scenario, params: VehicleParams) -> None:
        v, c = scenario.vehicle, scenario.chassis_control
        self.corners = corner_table(
            params,
            v.unsprung_mass_kg,
            v.tyre_vertical_stiffness_n_per_m,
            v.tyre_vertical_damping_n_s_per_m,
        )
        self.massive = v.unsprung_mass_kg > 0.0
        self.length, self.rate = initial_corners(self.corners)
        self.v_hp_prev = np.zeros((4, 3))
        self.have_prev = False
        self.settings = ControlSettings(
            abs_on=c.abs,
            tc_on=c.traction_control == "system",
            throttle_rate=v.throttle_rate_per_s,
            brake_rate=v.brake_rate_per_s,
            decel_threshold=c.abs_decel_threshold_mps2,
            slip_threshold=c.abs_slip_threshold,
            target_slip=c.tc_target_slip,
            margin=c.tc_margin_mps,
            wheel_radius=params.wheel_radius,
        ).record()
        self.control = initial_state()
        brakes = (params.brake_torque_front,) * 2 + (params.brake_torque_rear,) * 2
        self.brake_torque = np.array(brakes, dtype=float)
        self.ray_length = (
            unsprung_ray_length(params, self.corners) if self.massive else ray_length(params)
        )
        self.in_contact = np.ones(4)
        pt = scenario.powertrain
        self.powertrain = PowertrainParams(
            idle_rpm=pt.idle_rpm,
            torque_lag_s=pt.torque_lag_s,
            shift_time_s=pt.shift_time_s,
            mount_vertical_hz=pt.mount_vertical_hz,
            mount_roll_hz=pt.mount_roll_hz,
            mount_loss_factor=pt.mount_loss_factor,
        )
        self._pt_enabled = pt.enabled
        self.pt_state = initial_powertrain()
        self.pt_params = params_record(self.powertrain, params.com_m, enabled=False)

    def set_body_com(self, com_m: np.ndarray) -> None:
        """The chassis body's CoM (3,) m in m (the engine's lever is from it)."""
        self.pt_params = params_record(self.powertrain, com_m, enabled=self._pt_enabled)

    def body(self, params: VehicleParams) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The chassis body's (mass, CoM in m, principal inertia) when the wheels have
        mass, else None (the URDF's whole car)."""
        return sprung_body(params, self.corners) if self.massive else None


@jit
def car_step(  # type: ignore[no-untyped-def]
    chassis,
    hp_m,
    route_rows,
    h,
    L,
    road,
    grades,
    bumps,
    waves,
    patches,
    pmeta,
    ptab,
    n_steps,
    ray_len,
    s_hint,
    wheel_tab,
    car_tab,
    corner_tab,
    omega,
    kappa,
    tan_alpha,
    length,
    rate,
    v_hp_prev,
    have_prev,
    settings,
    control,
    brake_full,
    in_contact,
    throttle,
    brake,
    steer,
    dt,
    g,
    extra_force_w,
    pt_params,
    pt_state,
    ray,
    out,
):
    """One extended step between reading the chassis and applying forces (arguments as
    :func:`vehiclesim.physics.massless_step.wheels_step`, plus the corner table and states,
    the hardpoint velocities of the last step, the controller settings and state, the
    full-pressure brake torques (4,) N m, the wheels' contact flags (4,) of the last
    step and gravity g m/s^2). Fills ``ray`` and ``out`` (0-d EXT_DTYPE); False when a
    ray needs the general ray cast (then nothing but the hardpoints is filled)."""
    if not hardpoint_rays(
        chassis[()],
        hp_m,
        out[()],
        route_rows,
        h,
        L,
        road,
        grades,
        bumps,
        waves,
        patches,
        pmeta,
        ptab,
        n_steps,
        ray_len,
        s_hint,
        ray,
    ):
        return False
    car_forces(
        chassis,
        wheel_tab,
        car_tab,
        corner_tab,
        omega,
        kappa,
        tan_alpha,
        length,
        rate,
        v_hp_prev,
        have_prev,
        settings,
        control,
        brake_full,
        in_contact,
        throttle,
        brake,
        steer,
        dt,
        g,
        extra_force_w,
        pt_params,
        pt_state,
        ray,
        out,
    )
    return True


@jit
def car_forces(  # type: ignore[no-untyped-def]
    chassis,
    wheel_tab,
    car_tab,
    corner_tab,
    omega,
    kappa,
    tan_alpha,
    length,
    rate,
    v_hp_prev,
    have_prev,
    settings,
    control,
    brake_full,
    in_contact,
    throttle,
    brake,
    steer,
    dt,
    g,
    extra_force_w,
    pt_params,
    pt_state,
    ray,
    out,
):
    """The part of :func:`car_step` after the ray casts (``ray`` filled, ``out`` with the
    hardpoints): controllers, wheels, corners, drag and the wrench."""
    ch = chassis[()]
    o = out[()]
    p_hp = o["hp"]
    v_hp = o["v_hp"]
    C = ch["C_m_w"]
    a_hp = np.zeros((4, 3))
    if have_prev:
        for i in range(4):
            for j in range(3):
                a_hp[i, j] = (v_hp[i, j] - v_hp_prev[i, j]) / dt
    a_fwd = 0.0
    for i in range(4):
        a_fwd += 0.25 * (a_hp[i, 0] * C[0, 1] + a_hp[i, 1] * C[1, 1] + a_hp[i, 2] * C[2, 1])
    a_fwd = min(max(a_fwd, -A_FWD_MAX_MPS2), A_FWD_MAX_MPS2)  # an impact is not braking
    bt = o["brake_torque"]
    thr = control_step(
        settings[()], control[()], throttle, brake, omega, in_contact, a_fwd, dt, brake_full, bt
    )
    o["throttle"] = thr
    car = car_tab[()]
    w_driven = 0.5 * (omega[2] + omega[3])
    t_d = _drive_torque(car["max_drive_torque"], car["max_power"], car["omega_max"], thr, w_driven)
    t_drive = np.zeros(4)
    inertia_add = np.zeros(4)
    ptp = pt_params.view(PT_PARAMS_VIEW)[0]
    pts = pt_state.view(PT_STATE_VIEW)[0]
    engine = ptp.enabled != 0.0
    if engine:
        # t_d is the driver's wheel-torque demand; the powertrain delivers what it can
        t_d = powertrain_step(ptp, pts, thr, control[()]["brake"], w_driven, 2.0 * t_d, dt)
        inertia_add[2] = inertia_add[3] = pts.inertia_add
    t_drive[2] = t_drive[3] = t_d
    om = ch["omega_w"]
    wheel_step_ext(
        wheel_tab,
        car_tab,
        corner_tab,
        np.ascontiguousarray(C),
        p_hp,
        v_hp,
        a_hp,
        ray["hit"] != 0.0,
        np.ascontiguousarray(ray["dist"]),
        np.ascontiguousarray(ray["point"]),
        np.ascontiguousarray(ray["normal"]),
        np.ascontiguousarray(ray["mu"]),
        omega,
        kappa,
        tan_alpha,
        length,
        rate,
        t_drive,
        bt,
        inertia_add,
        steer,
        dt,
        g,
        om[0],
        om[1],
        om[2],
        o["wheel"],
        o["corner"],
    )
    apply = o["apply"]
    co = o["corner"]
    force, point = co["chassis_force"], co["point"]
    for i in range(4):
        for j in range(3):
            apply[i, j] = force[i, j]
            apply[i, 3 + j] = point[i, j]
    v_com, com = ch["v_com_w"], ch["com_w"]
    fx, fy, fz = drag_force_w(car["air_density"], car["drag_area"], v_com[0], v_com[1], v_com[2])
    apply[4, 0] = fx + extra_force_w[0]
    apply[4, 1] = fy + extra_force_w[1]
    apply[4, 2] = fz + extra_force_w[2]
    for j in range(3):
        apply[4, 3 + j] = com[j]
    wrench_about_com(apply, com, o["wrench"])
    if engine:
        mount_wrench(ptp, pts, dt, 1.0 / dt, C, o["wrench"])
