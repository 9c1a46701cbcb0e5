"""The car's wheels: suspension, tyre forces, wheel spin and steering (pure maths, numpy only).

The car is a raycast-wheel vehicle. The chassis is the one rigid body; the four wheels
are virtual (no unsprung mass). Each physics step the world module

1. reads the chassis pose ``C_m_w`` and computes the four hardpoints (suspension top
   mounts) ``p_hp_w = p_w + C_m_w @ params.hardpoints_m[i]`` and their velocities
   ``v_hp_w = v_w + omega_w x (p_hp_w - p_com_w)``;
2. casts a ray from each hardpoint along ``-z_m`` (``-C_m_w[:, 2]``) of length
   :func:`ray_length` and fills a :class:`Contact` (hit, distance along the ray, hit
   point, unit surface normal, road friction mu);
3. calls :func:`wheel_forces` and applies ``force_w[i]`` at ``contact.point_w[i]`` for
   every wheel with ``wheel_state.in_contact[i]`` (the rows of the others are zero);
4. keeps the returned :class:`WheelDynamics` for the next step.

Start the car with :func:`initial_wheel_dynamics` and place the m origin at height
:func:`static_ride_height` above flat ground with the chassis level: the spring free
lengths are computed from the static axle loads, so the car then sits in equilibrium.
The chassis centre of mass is ``params.com_m`` (m frame) and its mass ``params.mass``
(all of the car's mass: the wheels are massless except for their spin inertia).

The force model (suspension, tyre, low speed, wheel spin, diagnostics) and its compiled
kernels: :mod:`vehiclesim.physics.wheel_kernels`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from align.units import G0
from vehiclesim.physics.tyre import _tyre
from vehiclesim.physics.wheel_kernels import _ackermann, _drive_torque, drag_force_w, wheel_step
from vehiclesim.truth.types import WHEEL_NAMES, WheelState

__all__ = [
    "WHEEL_NAMES",
    "Commands",
    "Contact",
    "VehicleParams",
    "WheelDynamics",
    "ackermann_angles",
    "drive_torques",
    "initial_wheel_dynamics",
    "peak_slip_angle",
    "ray_length",
    "resistance_force_w",
    "static_loads",
    "static_ride_height",
    "tyre_forces",
    "wheel_forces",
]


_F8 = np.float64
# The compiled step's view of VehicleParams (structured records, read by field name).
# Per wheel: suspension, brake, and the tyre numbers of _tyre (magic formula: nominal
# load, load sensitivities, slip stiffness, cornering stiffness scale and saturation
# load, shapes C and curvatures E, and tan(pi / 2C) of both directions).
TYRE_DTYPE = np.dtype(
    [
        (n, _F8)
        for n in ("fz0", "pdx", "pdy", "pkx", "ky1", "ky2", "cx", "cy", "ex", "ey", "tx", "ty")
    ]
)
WHEEL_DTYPE = np.dtype(
    [
        ("spring", _F8),
        ("damper", _F8),
        ("free_length", _F8),
        ("brake_torque", _F8),
        ("tyre", TYRE_DTYPE),
    ]
)
# The car's scalars (the names of VehicleParams where they are its fields).
CAR_DTYPE = np.dtype(
    [
        (n, _F8)
        for n in (
            "wheel_radius",
            "wheel_inertia",
            "sigma_x",
            "sigma_y",
            "v_low",
            "v_clip",
            "v_eps",
            "low_speed_damping",
            "f_rr_r",
            "len_max",
            "len_bump",
            "anti_roll_front",
            "anti_roll_rear",
            "bump_stop_rate",
            "bump_stop_progression",
            "max_steer",
            "wheelbase",
            "half_track_front",
            "max_drive_torque",
            "max_power",
            "omega_max",
            "air_density",
            "drag_area",
        )
    ]
)
# What wheel_step returns: one value per wheel, the forces (4 x 3) and in_contact
# (1.0 / 0.0).
WHEEL_OUT_DTYPE = np.dtype(
    [
        ("omega", _F8, 4),
        ("load", _F8, 4),
        ("slip_ratio", _F8, 4),
        ("slip_angle", _F8, 4),
        ("kappa", _F8, 4),
        ("tan_alpha", _F8, 4),
        ("steer", _F8, 4),
        ("force", _F8, (4, 3)),
        ("in_contact", _F8, 4),
    ]
)


@dataclass(frozen=True)
class VehicleParams:
    """A full-size rear-wheel-drive sedan. SI units; m frame: x right, y forward, z up,
    origin at the rear axle centre at static ride height."""

    mass: float = 1550.0  # kg, the chassis body (whole car)
    # Principal inertia about the CoM along m: x (pitch), y (roll), z (yaw), kg m^2.
    inertia_m: tuple[float, float, float] = (2500.0, 550.0, 2800.0)
    wheelbase: float = 2.70  # m
    track_front: float = 1.55  # m
    track_rear: float = 1.55  # m
    com_height: float = 0.55  # m above flat ground at static ride height
    com_ahead_of_rear_axle: float = 1.20  # m
    wheel_radius: float = 0.31  # m
    wheel_inertia: float = 1.0  # kg m^2, spin inertia of one wheel + brake disc (+ driveline)
    hardpoint_height: float = 0.25  # m, strut top above the wheel centre at static ride
    # Suspension per corner, front and rear: wheel rates N/m, dampers N s/m (body
    # frequency ~1.5 Hz, damping ratio ~0.35 for the corner mass).
    spring_front: float = 32_000.0
    spring_rear: float = 36_000.0
    damper_front: float = 2_400.0
    damper_rear: float = 2_800.0
    anti_roll_front: float = 15_000.0  # N/m per unit of left-right compression difference
    anti_roll_rear: float = 6_000.0
    bump_travel: float = 0.08  # m of compression from static to the bump stop
    droop_travel: float = 0.10  # m of extension from static to full droop
    bump_stop_rate: float = 3.0e5  # N/m at first touch
    bump_stop_progression: float = 0.03  # m: F = k_bs d (1 + (d / d_p)^2), progressive
    # Drive (rear wheels, open differential) and brakes.
    max_drive_torque: float = 1200.0  # N m per driven wheel
    max_power: float = 150e3  # W at the wheels, both together
    omega_max: float = 220.0  # rad/s rev limit of the driven wheels (68 m/s)
    brake_torque_front: float = 2000.0  # N m per wheel at brake = 1
    brake_torque_rear: float = 1200.0
    max_steer: float = math.radians(35.0)  # rad, bicycle road-wheel angle limit
    rolling_resistance: float = 0.012  # dimensionless, F_rr = f Fz
    drag_area: float = 0.65  # m^2, C_d A
    air_density: float = 1.225  # kg/m^3
    # Tyre (magic formula, see module docstring).
    fz_nominal: float = 4000.0  # N, Fz0
    p_kx: float = 22.0  # longitudinal slip stiffness per unit load, 1/(unit slip)
    p_ky1: float = 25.0  # cornering stiffness scale: C_alpha(Fz0) = 0.8 p_ky1 Fz0, 1/rad
    p_ky2: float = 2.0  # load at which C_alpha saturates, in units of Fz0
    # Effective rear cornering stiffness / front at equal load: wider rear tyres plus
    # roll and compliance steer, lumped. The brief's rear-biased CoM (44 % front) with
    # identical tyres oversteers (load saturation of C_alpha); 1.5 gives a mild
    # understeer gradient of ~0.8 deg/g in the linear range.
    rear_cornering_factor: float = 1.5
    c_x: float = 1.40  # shape: sliding friction sin(C pi / 2) = 0.81 of the peak
    c_y: float = 1.30  # shape: sliding friction 0.89 of the peak
    e_x: float = 0.0
    e_y: float = 0.0
    p_dx: float = -0.08  # load sensitivity of the longitudinal friction
    p_dy: float = -0.10  # load sensitivity of the lateral friction
    sigma_x: float = 0.30  # m, longitudinal relaxation length
    sigma_y: float = 0.50  # m, lateral relaxation length
    v_low: float = 4.0  # m/s, below this the low-speed damper fades in
    low_speed_damping: float = 4.0  # s/m: damper N s/m per N of load at standstill
    v_clip: float = 1.0  # m/s, relaxed slips are clipped to max(peak, slip_vel / max(v, v_clip))
    v_eps: float = 0.5  # m/s, floor of |v_x| in the diagnostic slip ratio and angle
    # Derived (filled in __post_init__).
    _d: tuple = field(init=False, repr=False, compare=False)
    # (4,) WHEEL_DTYPE per wheel; car_table: a 0-d CAR_DTYPE record.
    wheel_table: np.ndarray = field(init=False, repr=False, compare=False)
    car_table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lf = self.wheelbase - self.com_ahead_of_rear_axle
        if not 0.0 < lf < self.wheelbase:
            raise ValueError("the CoM must lie between the axles")
        loads = static_loads(self)
        springs = (self.spring_front,) * 2 + (self.spring_rear,) * 2
        dampers = (self.damper_front,) * 2 + (self.damper_rear,) * 2
        free = tuple(self.hardpoint_height + f / k for f, k in zip(loads, springs, strict=True))
        brakes = (self.brake_torque_front,) * 2 + (self.brake_torque_rear,) * 2
        d = (
            springs,
            dampers,
            free,
            brakes,
            self.hardpoint_height + self.droop_travel,  # longest spring length in contact
            self.hardpoint_height - self.bump_travel,  # spring length at the bump stop
            tuple(
                (
                    self.fz_nominal,
                    self.p_dx,
                    self.p_dy,
                    self.p_kx,
                    self.p_ky1 * self.fz_nominal * scale,
                    self.p_ky2 * self.fz_nominal,
                    self.c_x,
                    self.c_y,
                    self.e_x,
                    self.e_y,
                    math.tan(0.5 * math.pi / self.c_x),
                    math.tan(0.5 * math.pi / self.c_y),
                )
                for scale in (1.0, 1.0, self.rear_cornering_factor, self.rear_cornering_factor)
            ),
        )
        object.__setattr__(self, "_d", d)
        # The same numbers as records for the compiled step (wheel_step).
        wheel_tab = np.array(
            [(springs[i], dampers[i], free[i], brakes[i], d[6][i]) for i in range(4)],
            dtype=WHEEL_DTYPE,
        )
        car_tab = np.array(
            (
                self.wheel_radius,
                self.wheel_inertia,
                self.sigma_x,
                self.sigma_y,
                self.v_low,
                self.v_clip,
                self.v_eps,
                self.low_speed_damping,
                self.rolling_resistance * self.wheel_radius,
                d[4],
                d[5],
                self.anti_roll_front,
                self.anti_roll_rear,
                self.bump_stop_rate,
                self.bump_stop_progression,
                self.max_steer,
                self.wheelbase,
                self.track_front / 2.0,
                self.max_drive_torque,
                self.max_power,
                self.omega_max,
                self.air_density,
                self.drag_area,
            ),
            dtype=CAR_DTYPE,
        )
        wheel_tab.flags.writeable = False
        car_tab.flags.writeable = False
        object.__setattr__(self, "wheel_table", wheel_tab)
        object.__setattr__(self, "car_table", car_tab)

    @property
    def hardpoints_m(self) -> np.ndarray:
        """(4, 3) m, strut top mounts in m, order fl, fr, rl, rr (x right: left is -x)."""
        h, L = self.hardpoint_height, self.wheelbase
        tf, tr = self.track_front / 2, self.track_rear / 2
        return np.array([[-tf, L, h], [tf, L, h], [-tr, 0.0, h], [tr, 0.0, h]])

    @property
    def wheel_centres_m(self) -> np.ndarray:
        """(4, 3) m, wheel centres at static ride height in m."""
        return self.hardpoints_m - np.array([0.0, 0.0, self.hardpoint_height])

    @property
    def com_m(self) -> np.ndarray:
        """(3,) m, chassis centre of mass in m (the URDF base inertial origin)."""
        return np.array([0.0, self.com_ahead_of_rear_axle, self.com_height - self.wheel_radius])

    @property
    def free_lengths(self) -> np.ndarray:
        """(4,) m, spring free lengths (hardpoint to wheel centre at zero spring force)."""
        return np.array(self._d[2])


def tyre_forces(
    params: VehicleParams, fz: float, mu: float, kappa: float, tan_alpha: float, wheel: int = 0
) -> tuple[float, float]:
    """Steady-state tyre forces (N): (F_x along the wheel heading, F_y to the left) for
    load ``fz`` (N), road friction ``mu``, slip ratio ``kappa`` and ``tan(alpha)`` (alpha
    + when the contact patch slides to the left, so F_y < 0 then) on ``wheel`` (index in
    WHEEL_NAMES: the rear tyres are stiffer in cornering, see ``rear_cornering_factor``)."""
    if fz <= 0.0:
        return 0.0, 0.0
    out = _tyre(params.wheel_table[wheel]["tyre"], fz, mu, kappa, tan_alpha)
    return out[0], out[1]


def peak_slip_angle(params: VehicleParams, fz: float, mu: float, wheel: int = 0) -> float:
    """The slip angle (rad) of the largest pure cornering force of ``wheel`` at load
    ``fz`` (N) and friction ``mu``: where ``C atan(B x - E (B x - atan(B x)))`` reaches
    pi / 2 (the magic formula's peak), solved for ``B x = u`` by Newton. It scales with
    mu (the cornering stiffness does not)."""
    k = params.wheel_table[wheel]["tyre"]
    cy, ey = float(k["cy"]), float(k["ey"])
    psi = math.tan(0.5 * math.pi / cy)
    u = psi
    for _ in range(50):
        f = (1.0 - ey) * u + ey * math.atan(u) - psi
        u -= f / ((1.0 - ey) + ey / (1.0 + u * u))
        if abs(f) < 1e-12:
            break
    fz0, pdy = float(k["fz0"]), float(k["pdy"])
    dy = mu * fz * (1.0 + pdy * (fz - fz0) / fz0)
    by = float(k["ky1"]) * math.sin(2.0 * math.atan(fz / float(k["ky2"]))) / (cy * dy)
    return math.atan(u / by)


def static_loads(params: VehicleParams) -> tuple[float, float, float, float]:
    """Static wheel loads on flat ground (N), order fl, fr, rl, rr (lever rule)."""
    w = params.mass * G0
    front = w * params.com_ahead_of_rear_axle / params.wheelbase / 2.0
    rear = w / 2.0 - front
    return (front, front, rear, rear)


def static_ride_height(params: VehicleParams) -> float:
    """Height (m) of the m origin above flat ground with the car level and at rest: the
    wheel radius, by the definition of m. The CoM is then ``params.com_height`` up."""
    return params.wheel_radius


def ray_length(params: VehicleParams) -> float:
    """Length (m) of the suspension ray from the hardpoint: full droop plus the radius.
    A hit farther away is out of contact."""
    return params.hardpoint_height + params.droop_travel + params.wheel_radius


class Commands(NamedTuple):
    """Driver commands: throttle 0..1 (negative: reverse), brake 0..1, steer rad (+ left),
    the bicycle road-wheel angle. Immutable (a named tuple: one a physics step)."""

    throttle: float = 0.0
    brake: float = 0.0
    steer: float = 0.0


@dataclass(frozen=True)
class Contact:
    """Terrain ray casts, world frame w. Arrays over the wheels (order fl, fr, rl, rr).

    hit      (4,) bool
    distance (4,) m along the ray from the hardpoint to the hit point
    point_w  (4, 3) m, hit point
    normal_w (4, 3) unit surface normal (pointing up, out of the road)
    mu       (4,) road friction coefficient under each wheel
    """

    hit: np.ndarray
    distance: np.ndarray
    point_w: np.ndarray
    normal_w: np.ndarray
    mu: np.ndarray


class WheelDynamics(NamedTuple):
    """Wheel states carried between steps, each (4,). Immutable (a named tuple: five
    times cheaper to build than a frozen dataclass, and it is built every step).

    omega     rad/s spin (+ rolling forward)
    kappa     relaxed longitudinal slip (the tyre's longitudinal deflection / sigma_x)
    tan_alpha relaxed lateral slip tan(alpha') (lateral deflection / sigma_y), + sliding left
    """

    omega: np.ndarray
    kappa: np.ndarray
    tan_alpha: np.ndarray


def initial_wheel_dynamics(params: VehicleParams, speed: float = 0.0) -> WheelDynamics:
    """Wheels rolling freely at ``speed`` (m/s) along the heading, tyres undeflected."""
    return WheelDynamics(
        omega=np.full(4, speed / params.wheel_radius),
        kappa=np.zeros(4),
        tan_alpha=np.zeros(4),
    )


def ackermann_angles(params: VehicleParams, steer: float) -> tuple[float, float]:
    """Road-wheel angles (left, right) in rad (+ left) for a bicycle angle ``steer``
    (clipped to ``params.max_steer``): both front wheel axes pass through the turn
    centre on the rear axle line, so the inner wheel steers more."""
    return _ackermann(params.max_steer, params.wheelbase, params.track_front / 2.0, steer)


def drive_torques(params: VehicleParams, throttle: float, omega: np.ndarray) -> float:
    """Drive torque (N m) on each rear wheel: open differential, torque and power limits
    and a rev limiter on the mean driven wheel speed (``omega`` (4,) rad/s)."""
    return _drive_torque(
        params.max_drive_torque,
        params.max_power,
        params.omega_max,
        throttle,
        0.5 * (float(omega[2]) + float(omega[3])),
    )


def resistance_force_w(
    params: VehicleParams, v_w: np.ndarray, wind_w: np.ndarray | None = None
) -> np.ndarray:
    """Aerodynamic drag (3,) N on the chassis, to apply at the CoM (``v_w`` (3,) m/s of the
    CoM, ``wind_w`` (3,) m/s air velocity). Rolling resistance is in the wheels."""
    va = v_w if wind_w is None else v_w - wind_w
    return np.array(
        drag_force_w(params.air_density, params.drag_area, float(va[0]), float(va[1]), float(va[2]))
    )


def wheel_outputs(out: np.ndarray) -> tuple[np.ndarray, WheelDynamics, WheelState]:
    """``(force_w (4, 3), WheelDynamics, WheelState)`` as views of a :func:`wheel_step`
    output (0-d WHEEL_OUT_DTYPE)."""
    om = out["omega"]
    state = WheelState(
        omega=om,
        load=out["load"],
        in_contact=out["in_contact"] != 0.0,  # 1.0 / 0.0
        slip_ratio=out["slip_ratio"],
        slip_angle=out["slip_angle"],
        steer=out["steer"],
    )
    dyn = WheelDynamics(om, out["kappa"], out["tan_alpha"])
    return out["force"], dyn, state


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def wheel_forces(
    params: VehicleParams,
    C_m_w: np.ndarray,
    v_hardpoint_w: np.ndarray,
    contact: Contact,
    wheels: WheelDynamics,
    cmd: Commands,
    dt: float,
    omega_w: np.ndarray | None = None,
) -> tuple[np.ndarray, WheelDynamics, WheelState]:
    """One physics step of the four wheels (pure: inputs are not modified).

    C_m_w         (3, 3) chassis attitude, m to w
    v_hardpoint_w (4, 3) m/s, velocity of each hardpoint (chassis-fixed point), w
    contact       ray-cast results (see :class:`Contact`)
    wheels        wheel states at the start of the step
    cmd           driver commands held over the step
    dt            s, step length
    omega_w       optional (3,) rad/s chassis angular rate in w: with it the tyre slip
                  uses the velocity of the chassis point at the contact patch (``v_hp +
                  omega x (point - hardpoint)``), which adds the scrub of roll and pitch;
                  without it the hardpoint velocity (error: roll rate x ~0.56 m)

    Returns ``force_w`` (4, 3) N to apply at ``contact.point_w`` (suspension and tyre
    together; zero rows for wheels out of contact), the wheel states at the end of the
    step and the diagnostics. The maths is :func:`wheel_step` (compiled).
    """
    use_rate = omega_w is not None
    wx, wy, wz = (
        (float(omega_w[0]), float(omega_w[1]), float(omega_w[2])) if use_rate else (0.0, 0.0, 0.0)
    )
    out = np.empty((), WHEEL_OUT_DTYPE)
    wheel_step(
        params.wheel_table,
        params.car_table,
        _f64(C_m_w),
        _f64(v_hardpoint_w),
        np.ascontiguousarray(contact.hit, dtype=np.bool_),
        _f64(contact.distance),
        _f64(contact.normal_w),
        _f64(contact.mu),
        _f64(wheels.omega),
        _f64(wheels.kappa),
        _f64(wheels.tan_alpha),
        float(cmd.throttle),
        float(cmd.brake),
        float(cmd.steer),
        float(dt),
        use_rate,
        wx,
        wy,
        wz,
        out[()],
    )
    return wheel_outputs(out)
