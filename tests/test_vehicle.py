"""Pure-maths tests of vehiclesim.physics.vehicle: tyre curves, steering, wheel spin, and the
car's behaviour on a rigid rig (a rigid body without roll and pitch on a plane) driven
by the real wheel_forces. No PyBullet here: the physics-in-the-loop checks live with
the world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehiclesim.physics.vehicle import (
    Commands,
    Contact,
    VehicleParams,
    WheelDynamics,
    ackermann_angles,
    drive_torques,
    initial_wheel_dynamics,
    ray_length,
    static_loads,
    static_ride_height,
    tyre_forces,
    wheel_forces,
)

P = VehicleParams()
G = 9.80665
DT = 1.0 / 400.0


class Rig:
    """The car as a rigid body that can translate in 3-D and yaw about the plane normal
    but not roll or pitch, on an infinite plane tilted nose-up by ``slope`` rad. The
    ground truth of forces is the sum of wheel_forces plus gravity (semi-implicit Euler,
    the same order of operations as the physics engine)."""

    def __init__(
        self, slope: float = 0.0, mu: float = 0.9, v0: float = 0.0, params: VehicleParams = P
    ) -> None:
        c, s = math.cos(slope), math.sin(slope)
        self.R_slope = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        self.n = self.R_slope[:, 2].copy()
        self.p = self.R_slope @ np.array([0.0, 0.0, static_ride_height(params)])
        self.psi = 0.0
        self.r = 0.0  # yaw rate about n, rad/s
        self.v = self.R_slope @ np.array([0.0, v0, 0.0])  # CoM velocity, w
        self.wheels = initial_wheel_dynamics(params, v0)
        self.mu = np.full(4, mu)
        self.params = params
        self.accel = np.zeros(3)

    @property
    def C_m_w(self) -> np.ndarray:
        c, s = math.cos(self.psi), math.sin(self.psi)
        return self.R_slope @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def v_m(self) -> np.ndarray:
        """CoM velocity in m."""
        return self.C_m_w.T @ self.v

    def step(self, cmd: Commands, dt: float = DT):
        p = self.params
        C = self.C_m_w
        z = C[:, 2]
        hp_w = self.p + p.hardpoints_m @ C.T
        dist = (hp_w @ self.n) / (self.n @ z)
        point = hp_w - dist[:, None] * z
        contact = Contact(
            hit=np.ones(4, bool),
            distance=dist,
            point_w=point,
            normal_w=np.tile(self.n, (4, 1)),
            mu=self.mu,
        )
        com = self.p + C @ p.com_m
        omega_w = self.r * self.n
        v_hp = self.v + np.cross(omega_w, hp_w - com)
        force, self.wheels, ws = wheel_forces(p, C, v_hp, contact, self.wheels, cmd, dt, omega_w)
        f = force.sum(axis=0) + np.array([0.0, 0.0, -G * p.mass])
        moment = float(np.cross(point - com, force).sum(axis=0) @ self.n)
        self.accel = f / p.mass
        self.v = self.v + self.accel * dt
        # self.v is the CoM velocity; the m origin moves with v + omega x (p - com).
        self.p = self.p + (self.v + np.cross(omega_w, self.p - com)) * dt
        self.r += moment / p.inertia_m[2] * dt
        self.psi += self.r * dt
        return force, ws


def run(rig: Rig, cmd: Commands, seconds: float):
    out = None
    for _ in range(round(seconds / DT)):
        out = rig.step(cmd)
    return out


# ----------------------------------------------------------------------- tyre curves


def test_tyre_zero_slip_gives_zero_force():
    fx, fy = tyre_forces(P, 4000.0, 0.9, 0.0, 0.0)
    assert fx == 0.0 and fy == 0.0


@pytest.mark.parametrize(
    "kappa,ta", [(0.03, 0.0), (0.3, 0.0), (0.0, 0.05), (0.0, 0.4), (0.05, 0.07)]
)
def test_tyre_odd_symmetry(kappa, ta):
    fx, fy = tyre_forces(P, 4000.0, 0.9, kappa, ta)
    gx, gy = tyre_forces(P, 4000.0, 0.9, -kappa, -ta)
    assert gx == pytest.approx(-fx, rel=1e-12, abs=1e-9)
    assert gy == pytest.approx(-fy, rel=1e-12, abs=1e-9)
    # Forces oppose the slip of the contact patch: + kappa drives, + alpha pushes right.
    assert fx * kappa >= 0.0 and fy * ta <= 0.0


@pytest.mark.parametrize("mu", [0.1, 0.5, 0.9, 1.1])
def test_tyre_peak_is_mu_fz_at_nominal_load(mu):
    fz = P.fz_nominal  # load sensitivity is referenced to this load: peak = mu Fz exactly
    kap = np.linspace(0.0, 1.0, 4001)
    fx = np.array([tyre_forces(P, fz, mu, k, 0.0)[0] for k in kap])
    ta = np.tan(np.radians(np.linspace(0.0, 30.0, 3001)))
    fy = -np.array([tyre_forces(P, fz, mu, 0.0, t)[1] for t in ta])
    # 1 %: the sampled grid resolves the peak to far better than that.
    assert fx.max() == pytest.approx(mu * fz, rel=0.01)
    assert fy.max() == pytest.approx(mu * fz, rel=0.01)
    k_peak = kap[fx.argmax()]
    a_peak = math.degrees(math.atan(ta[fy.argmax()]))
    if mu >= 0.5:  # typical dry/wet road: peak slip 5-20 %, peak slip angle 3-12 deg
        assert 0.05 <= k_peak <= 0.2
        assert 3.0 <= a_peak <= 12.0
    # Slip stiffness does not depend on mu, so the peak moves in with mu.
    assert k_peak <= 0.2 * mu / 0.5 + 0.02
    # Sliding (locked wheel, 90 deg) keeps a realistic 70-95 % of the peak.
    assert 0.7 * mu * fz <= tyre_forces(P, fz, mu, -1.0, 0.0)[0] * -1 <= 0.95 * mu * fz


def test_tyre_load_sensitivity_and_cornering_stiffness():
    fz_front = static_loads(P)[0]
    d = 1e-5
    c_alpha = -tyre_forces(P, fz_front, 0.9, 0.0, d)[1] / d
    # The brief's realistic range for a front tyre of a full-size sedan, N/rad.
    assert 60e3 <= c_alpha <= 100e3
    c_small = -tyre_forces(P, 2000.0, 0.9, 0.0, d)[1] / d
    c_big = -tyre_forces(P, 8000.0, 0.9, 0.0, d)[1] / d
    assert c_small < c_alpha < c_big < c_small * 4.0  # grows with load, less than linearly
    # Load sensitivity: the friction coefficient falls with load.
    peak = [
        max(tyre_forces(P, fz, 0.9, k, 0.0)[0] for k in np.linspace(0, 0.4, 801)) / fz
        for fz in (2000.0, 4000.0, 8000.0)
    ]
    assert peak[0] > peak[1] > peak[2]
    # Stiffness does not depend on mu (B = C_slip / (C D)).
    c_ice = -tyre_forces(P, fz_front, 0.1, 0.0, d)[1] / d
    assert c_ice == pytest.approx(c_alpha, rel=1e-3)


def test_combined_slip_reduces_both_forces():
    fz, mu = 4000.0, 0.9
    ta = math.tan(math.radians(4.0))
    fy_pure = tyre_forces(P, fz, mu, 0.0, ta)[1]
    fx_pure = tyre_forces(P, fz, mu, 0.08, 0.0)[0]
    fx, fy = tyre_forces(P, fz, mu, 0.08, ta)
    assert abs(fy) < 0.8 * abs(fy_pure)
    assert abs(fx) < abs(fx_pure)
    # Never outside the friction ellipse, whatever the slips.
    for k in np.linspace(-1, 1, 41):
        for t in np.linspace(-1, 1, 41):
            fx, fy = tyre_forces(P, fz, mu, k, t)
            assert math.hypot(fx, fy) <= mu * fz * 1.0001


# -------------------------------------------------------------------------- steering


@pytest.mark.parametrize("steer_deg", [2.0, 10.0, 25.0, -15.0])
def test_ackermann_axes_meet_on_rear_axle(steer_deg):
    s = math.radians(steer_deg)
    dl, dr = ackermann_angles(P, s)
    # Inner wheel steers more, both in the commanded direction.
    inner, outer = (dl, dr) if s > 0 else (dr, dl)
    assert abs(inner) > abs(s) > abs(outer) > 0.0
    assert np.sign(inner) == np.sign(outer) == np.sign(s)
    # Each wheel's axle line (through its centre, perpendicular to its heading) meets
    # the rear axle line y = 0 at x = x_w - L tan(90 deg - delta)... i.e. x_w - L / tan(delta).
    hp = P.hardpoints_m
    x_l = hp[0, 0] - P.wheelbase / math.tan(dl)
    x_r = hp[1, 0] - P.wheelbase / math.tan(dr)
    x_bicycle = -P.wheelbase / math.tan(s)
    assert x_l == pytest.approx(x_r, abs=1e-9)
    assert x_l == pytest.approx(x_bicycle, abs=1e-9)


def test_steer_is_clipped():
    assert ackermann_angles(P, 2.0) == ackermann_angles(P, P.max_steer)
    assert ackermann_angles(P, 0.0) == (0.0, 0.0)


# ------------------------------------------------------------------ static and spin


def test_static_equilibrium_at_ride_height():
    rig = Rig()
    force, ws = rig.step(Commands(brake=1.0))
    # Springs carry the weight exactly (free lengths from the static loads).
    assert force[:, 2].sum() == pytest.approx(P.mass * G, rel=1e-9)
    np.testing.assert_allclose(ws.load, static_loads(P), rtol=1e-9)
    # No pitch moment about the CoM.
    com = rig.p + P.com_m
    pts = rig.p + P.wheel_centres_m - np.array([0, 0, P.wheel_radius])
    assert abs(np.cross(pts - com, force).sum(axis=0)[0]) < 1e-6 * P.mass * G
    assert ray_length(P) > P.hardpoint_height + P.wheel_radius


def test_airborne_wheel_spins_freely_and_brake_locks_it():
    contact = Contact(
        hit=np.zeros(4, bool),
        distance=np.full(4, np.inf),
        point_w=np.zeros((4, 3)),
        normal_w=np.tile([0.0, 0.0, 1.0], (4, 1)),
        mu=np.full(4, 0.9),
    )
    wd = WheelDynamics(np.array([10.0, 10.0, 0.0, 0.0]), np.zeros(4), np.zeros(4))
    force, wd2, ws = wheel_forces(
        P, np.eye(3), np.zeros((4, 3)), contact, wd, Commands(throttle=1.0), DT
    )
    assert not force.any() and not ws.in_contact.any()
    expected = P.max_drive_torque * DT / P.wheel_inertia  # from rest: torque limit
    np.testing.assert_allclose(wd2.omega, [10.0, 10.0, expected, expected], rtol=1e-12)
    _, wd3, _ = wheel_forces(P, np.eye(3), np.zeros((4, 3)), contact, wd, Commands(brake=1.0), DT)
    # 2000 N m on 1 kg m^2 stops 10 rad/s in 5 ms: two steps; never reverses.
    _, wd4, _ = wheel_forces(P, np.eye(3), np.zeros((4, 3)), contact, wd3, Commands(brake=1.0), DT)
    assert 0.0 < wd3.omega[0] < 10.0
    assert wd4.omega[0] == 0.0 and wd4.omega[2] == 0.0


@pytest.mark.parametrize("speed", [0.5, 5.0, 20.0, 40.0])
def test_wheel_spin_is_stable_and_settles_on_the_tyre_curve(speed):
    """Chassis held at constant speed (infinite mass); a drive torque step on the rear
    wheels. The stiff wheel equation must settle without oscillating, on the steady
    state that the static tyre curve predicts."""
    p = P
    h = p.hardpoint_height + p.wheel_radius
    contact = Contact(
        hit=np.ones(4, bool),
        distance=np.full(4, h),
        point_w=np.zeros((4, 3)),
        normal_w=np.tile([0.0, 0.0, 1.0], (4, 1)),
        mu=np.full(4, 0.9),
    )
    v_hp = np.tile([0.0, speed, 0.0], (4, 1))
    wd = initial_wheel_dynamics(p, speed)
    cmd = Commands(throttle=0.25)  # 300 N m per rear wheel at low speed: about 0.12 g
    om = []
    for _ in range(round(2.0 / DT)):
        _, wd, ws = wheel_forces(p, np.eye(3), v_hp, contact, wd, cmd, DT)
        om.append(wd.omega[2])
    om = np.array(om)
    # The wheel against the tyre's spring is a real mode (~27 Hz, damped by v / sigma and
    # the low-speed damper); a numerically unstable scheme would show the step-to-step
    # sign flips of a period-2 oscillation, and a growing or undamped one.
    d = np.diff(om)
    d = d[np.abs(d) > 1e-9]  # 1e-9 rad/s: round-off of the settled value
    flips = d[:-1] * d[1:] < 0.0
    assert not np.any(flips[:-1] & flips[1:])
    dev = np.abs(om - om[-1])
    n = round(0.25 / DT)
    assert dev[n : 2 * n].max() < 0.2 * dev[:n].max() + 1e-9
    assert dev[4 * n :].max() < 1e-6 * om[-1]
    kappa = (om[-1] * p.wheel_radius - speed) / speed
    assert 0.002 < kappa < 0.05
    if speed >= p.v_low:  # below, the low-speed damper carries part of the force
        fz = ws.load[2]
        torque = drive_torques(p, cmd.throttle, wd.omega)  # power-limited at speed
        fx_needed = torque / p.wheel_radius - p.rolling_resistance * fz
        fx_curve = tyre_forces(p, fz, 0.9, kappa, 0.0, 2)[0]
        # 1e-6: settled (checked above); the steady state of the relaxation is exact.
        assert fx_curve == pytest.approx(fx_needed, rel=1e-6)


# ----------------------------------------------------------------- whole-car rig


def test_traction_at_0p2g_slips_a_few_percent():
    rig = Rig(v0=15.0)
    # Drive torque for 0.2 g plus the rolling resistance of all four wheels.
    torque = (0.2 + P.rolling_resistance) * P.mass * G * P.wheel_radius / 2
    _, ws = run(rig, Commands(throttle=torque / P.max_drive_torque), 2.0)
    assert rig.accel @ rig.C_m_w[:, 1] == pytest.approx(0.2 * G, rel=0.03)  # 3 %: rr share
    assert 0.01 <= ws.slip_ratio[2] <= 0.05 and 0.01 <= ws.slip_ratio[3] <= 0.05
    assert abs(ws.slip_ratio[0]) < 0.005  # undriven wheels only roll


def test_full_brake_locks_wheels_and_decelerates_near_mu_g():
    mu = 0.9
    rig = Rig(v0=25.0, mu=mu)
    v = []
    for _ in range(round(4.0 / DT)):
        _, ws = rig.step(Commands(brake=1.0))
        v.append(rig.v_m[1])
        if v[-1] < 5.0:
            break
    v = np.array(v)
    assert np.all(ws.omega == 0.0)  # all four locked, no ABS
    sel = (v < 20.0) & (v > 8.0)
    decel = -np.polyfit(np.arange(sel.sum()) * DT, v[sel], 1)[0]
    # A locked tyre slides at 70-95 % of the peak friction (dry asphalt, no ABS).
    assert 0.7 * mu * G <= decel <= 0.95 * mu * G


def test_full_throttle_on_ice_spins_the_driven_wheels():
    mu = 0.1
    rig = Rig(mu=mu)
    _, ws = run(rig, Commands(throttle=1.0), 2.0)
    assert ws.slip_ratio[2] > 1.0 and ws.slip_ratio[3] > 1.0
    a = rig.accel @ rig.C_m_w[:, 1]
    assert 0.0 < a <= mu * G  # the car creeps forward on what the ice gives
    assert np.all(ws.omega[2:] <= P.omega_max)


@pytest.mark.slow
@pytest.mark.parametrize("grade", [0.1, -0.1])
def test_standstill_on_10_percent_slope_with_brakes(grade):
    rig = Rig(slope=math.atan(grade))
    run(rig, Commands(brake=1.0), 1.0)  # settle the tyre springs
    p0 = rig.p.copy()
    _, ws = run(rig, Commands(brake=1.0), 10.0)
    # No creep: under 0.1 mm in 10 s, nothing moving (the settled springs hold).
    assert np.linalg.norm(rig.p - p0) < 1e-4
    assert np.linalg.norm(rig.v) < 1e-5
    assert np.all(ws.omega == 0.0)
    # Without brakes it rolls down (10 % > rolling resistance).
    _, ws = run(rig, Commands(), 1.0)
    assert rig.v_m[1] * np.sign(grade) < -0.3


@pytest.mark.slow
def test_start_from_rest_to_40mps_is_smooth():
    rig = Rig()
    sr, speed = [], []
    while rig.v_m[1] < 40.0 and len(speed) < round(30.0 / DT):
        _, ws = rig.step(Commands(throttle=1.0))
        sr.append(ws.slip_ratio[2])
        speed.append(rig.v_m[1])
    speed = np.array(speed)
    sr = np.array(sr)
    assert speed[-1] >= 40.0
    assert np.all(np.diff(speed) > 0.0)
    # No step-to-step ringing of the stiff wheel: after the launch the slip changes by
    # less than 0.5 % per step (it varies only with speed and power).
    assert np.max(np.abs(np.diff(sr[round(0.5 / DT) :]))) < 0.005


@pytest.mark.slow
def test_stop_from_speed_and_stand():
    rig = Rig(v0=10.0)
    run(rig, Commands(brake=0.4), 4.0)
    p0 = rig.p.copy()
    run(rig, Commands(brake=0.4), 3.0)
    assert np.linalg.norm(rig.p - p0) < 1e-3 and np.linalg.norm(rig.v) < 1e-4


@pytest.mark.slow
def test_cornering_has_side_slip_and_slides_at_the_limit():
    rig = Rig(v0=15.0)
    steer = math.radians(3.0)
    # Throttle to hold speed in the turn (the lateral forces have a drag component).
    for _ in range(round(6.0 / DT)):
        th = min(max(0.5 * (15.0 - rig.v_m[1]), 0.0), 1.0)
        rig.step(Commands(throttle=th, steer=steer))
    v_m = rig.v_m
    a_lat = float(np.cross(rig.v, rig.accel)[2]) / np.linalg.norm(rig.v)
    # Velocity of the m origin (rear axle centre) in m: CoM velocity + omega x lever.
    v_rear_x = v_m[0] + rig.r * P.com_ahead_of_rear_axle
    beta_rear = math.degrees(math.atan2(v_rear_x, v_m[1]))
    # A kinematic (Coulomb) car has v_x = 0 at the rear axle; real tyres need slip
    # angles: the rear axle slides outwards (to the right, + x, in a left turn). At
    # 0.45 g: rear lateral force / cornering stiffness ~ 1.5 deg; at least 0.5 deg.
    assert 0.3 * G < a_lat < 0.6 * G
    assert beta_rear > 0.5
    # The understeer of a bicycle with these tyres: yaw rate below kinematic v delta / L.
    assert rig.r < 15.0 * steer / P.wheelbase

    # Same turn on a wet road at higher speed: the lateral demand (v^2 delta / L = 1.9 g)
    # exceeds mu g, so the car slides: lateral acceleration stays below mu g.
    mu = 0.5
    rig = Rig(v0=25.0, mu=mu)
    a = []
    for _ in range(round(3.0 / DT)):
        rig.step(Commands(steer=math.radians(8.0)))
        a.append(np.linalg.norm(rig.accel[:2]))
    assert max(a) <= mu * G * 1.05  # 5 %: load sensitivity at light loads raises mu


def test_compiled_wheel_step_equals_its_python_source():
    """numba's compiled wheel_step and the same function run as Python agree (the escape
    hatch ALIGN_NUMBA=0 runs the Python), on random contacts, slips and commands."""
    from vehiclesim.physics.vehicle import WHEEL_OUT_DTYPE
    from vehiclesim.physics.wheel_kernels import wheel_step

    py = getattr(wheel_step, "py_func", wheel_step)
    rng = np.random.default_rng(11)
    for _ in range(50):
        C = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        C = C * np.sign(np.linalg.det(C))
        normal = np.tile([0.0, 0.0, 1.0], (4, 1)) + rng.normal(0, 0.05, (4, 3))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        args = (
            P.wheel_table,
            P.car_table,
            C,
            rng.normal(0, 10, (4, 3)),
            rng.random(4) < 0.8,
            rng.uniform(0.4, 0.7, 4),
            normal,
            rng.uniform(0.1, 1, 4),
            rng.normal(0, 50, 4),
            rng.normal(0, 0.1, 4),
            rng.normal(0, 0.1, 4),
            float(rng.random()),
            float(rng.random() * (rng.random() < 0.3)),
            float(rng.normal(0, 0.2)),
            DT,
            True,
            *rng.normal(0, 0.5, 3).tolist(),
        )
        a, b = np.empty((), WHEEL_OUT_DTYPE), np.empty((), WHEEL_OUT_DTYPE)
        wheel_step(*args, a[()])
        py(*args, b[()])
        # The same operations in the same order; libm and numba may round differently
        # in the last bit (transcendentals), amplified by at most the slip stiffness.
        np.testing.assert_allclose(
            a.reshape(1).view(np.float64), b.reshape(1).view(np.float64), rtol=1e-12, atol=1e-9
        )
