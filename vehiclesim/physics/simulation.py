"""The physics loop: chassis state -> ray casts -> wheel forces -> PyBullet step.

:class:`PhysicsSim` owns the route, the terrain, the PyBullet world, the vehicle
parameters and wheel states, and the driver. One master seed is split with
``numpy.random.SeedSequence`` into per-component generators, so adding a component
never changes another's random numbers.

Per step, everything between two PyBullet calls is one compiled kernel,
:func:`wheels_step` (hardpoint kinematics, the four terrain ray casts, the wheel model,
drag): numpy and Python floats cost microseconds per operation on 3-vectors, and the
physics must run 30x real time. The kernel reuses the module kernels
(:func:`vehiclesim.physics.terrain.ray_cast_road`, :func:`vehiclesim.physics.vehicle.wheel_step`),
so
the maths exists once; when a ray leaves the fast path the step falls back to
``Terrain.ray_cast`` and ``wheel_forces`` (the same maths, numpy around it).
"""

from __future__ import annotations

import time

import numpy as np

from compiled import jit
from vehiclesim.physics.driver import Driver
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.terrain import RAY_DTYPE, Terrain, ray_cast_road, ray_outputs
from vehiclesim.physics.vehicle import (
    WHEEL_OUT_DTYPE,
    Commands,
    Contact,
    VehicleParams,
    drag_force_w,
    initial_wheel_dynamics,
    ray_length,
    resistance_force_w,
    wheel_forces,
    wheel_outputs,
    wheel_step,
)
from vehiclesim.physics.world import C_from_quat_xyzw, World
from vehiclesim.scenario import Scenario
from vehiclesim.truth.types import ChassisState, WheelState

# Order of the child seeds of the master SeedSequence: append, never reorder.
SEED_COMPONENTS = ("terrain", "spare")
_BRAKES_ON = Commands(throttle=0.0, brake=1.0, steer=0.0)


def component_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators per component from one master seed."""
    children = np.random.SeedSequence(seed).spawn(len(SEED_COMPONENTS))
    return {
        name: np.random.default_rng(ss) for name, ss in zip(SEED_COMPONENTS, children, strict=False)
    }


_F8 = np.float64
# The chassis record filled by chassis_from_com (ChassisState views into it): the m
# origin's p_w, v_w, C_m_w, omega_wm_m, then PyBullet's CoM position, velocity, omega_w.
CHASSIS_DTYPE = np.dtype(
    [
        ("p_w", _F8, 3),
        ("v_w", _F8, 3),
        ("C_m_w", _F8, (3, 3)),
        ("omega_wm_m", _F8, 3),
        ("com_w", _F8, 3),
        ("v_com_w", _F8, 3),
        ("omega_w", _F8, 3),
    ]
)
# The per-step output record of wheels_step (with the RAY_DTYPE rows of the four rays).
STEP_DTYPE = np.dtype(
    [
        ("wheel", WHEEL_OUT_DTYPE),  # vehiclesim.physics.vehicle.wheel_step output
        ("hp", _F8, (4, 3)),  # hardpoints, w
        ("v_hp", _F8, (4, 3)),  # hardpoint velocities, w
        # forces (N) and their points (m), w: the four wheels at their contacts, then
        # drag + extra force at the CoM
        ("apply", _F8, (5, 6)),
        ("wrench", _F8, 6),  # their sum: force (N) and torque about the CoM (N m), w
    ]
)


@jit
def wrench_about_com(apply, com_w, out):  # type: ignore[no-untyped-def]
    """Sum of forces at points, ``apply`` (n, 6) rows (F_w, p_w), as a force and a torque
    about the CoM com_w (3,): ``out`` (6,) = (F, sum (p - com) x F), N and N m, w.

    The same sums, in the same order, as PyBullet's accumulation of applyExternalForce
    calls (force += F; torque += (p - com) x F): one force and one torque call replace
    five force calls (measured: body rates equal to 1e-17 rad/s after a step)."""
    fx = fy = fz = tx = ty = tz = 0.0
    for i in range(apply.shape[0]):
        f0, f1, f2 = apply[i, 0], apply[i, 1], apply[i, 2]
        r0, r1, r2 = apply[i, 3] - com_w[0], apply[i, 4] - com_w[1], apply[i, 5] - com_w[2]
        fx += f0
        fy += f1
        fz += f2
        tx += r1 * f2 - r2 * f1
        ty += r2 * f0 - r0 * f2
        tz += r0 * f1 - r1 * f0
    out[0], out[1], out[2], out[3], out[4], out[5] = fx, fy, fz, tx, ty, tz


@jit
def chassis_from_com(pos, q, v, w, com_m, out):  # type: ignore[no-untyped-def]
    """PyBullet's CoM state -> the m origin's (the maths of
    :func:`vehiclesim.physics.world.m_origin_from_com`), into ``out``.

    pos (3,) CoM position m, q (4,) quaternion xyzw (scalar last), v (3,) CoM velocity
    m/s, w (3,) omega_w rad/s (all w); com_m (3,) the CoM in m. ``out`` (0-d
    CHASSIS_DTYPE) gets p_w, v_w, C_m_w, omega_wm_m, then the CoM position, velocity and
    omega_w."""
    x, y, z, s = q[0], q[1], q[2], q[3]
    c00, c01, c02 = 1 - 2 * (y * y + z * z), 2 * (x * y - s * z), 2 * (x * z + s * y)
    c10, c11, c12 = 2 * (x * y + s * z), 1 - 2 * (x * x + z * z), 2 * (y * z - s * x)
    c20, c21, c22 = 2 * (x * z - s * y), 2 * (y * z + s * x), 1 - 2 * (x * x + y * y)
    cx, cy, cz = com_m[0], com_m[1], com_m[2]
    r0 = c00 * cx + c01 * cy + c02 * cz  # m origin -> CoM, in w
    r1 = c10 * cx + c11 * cy + c12 * cz
    r2 = c20 * cx + c21 * cy + c22 * cz
    w0, w1, w2 = w[0], w[1], w[2]
    o = out[()]
    p_w, v_w, C, om = o["p_w"], o["v_w"], o["C_m_w"], o["omega_wm_m"]
    p_w[0], p_w[1], p_w[2] = pos[0] - r0, pos[1] - r1, pos[2] - r2
    v_w[0] = v[0] - (w1 * r2 - w2 * r1)
    v_w[1] = v[1] - (w2 * r0 - w0 * r2)
    v_w[2] = v[2] - (w0 * r1 - w1 * r0)
    C[0, 0], C[0, 1], C[0, 2] = c00, c01, c02
    C[1, 0], C[1, 1], C[1, 2] = c10, c11, c12
    C[2, 0], C[2, 1], C[2, 2] = c20, c21, c22
    om[0] = c00 * w0 + c10 * w1 + c20 * w2
    om[1] = c01 * w0 + c11 * w1 + c21 * w2
    om[2] = c02 * w0 + c12 * w1 + c22 * w2
    com, v_com, omega_w = o["com_w"], o["v_com_w"], o["omega_w"]
    for i in range(3):
        com[i] = pos[i]
        v_com[i] = v[i]
        omega_w[i] = w[i]


@jit
def hardpoints_w(chassis, hp_m, p_hp_w, v_hp_w):  # type: ignore[no-untyped-def]
    """Hardpoint positions p_hp_w (4, 3) m and velocities v_hp_w (4, 3) m/s, w, of the
    chassis-fixed points hp_m (4, 3) (m frame), from a chassis record (CHASSIS_DTYPE)."""
    p, q, v, w = chassis["p_w"], chassis["com_w"], chassis["v_com_w"], chassis["omega_w"]
    px, py, pz = p[0], p[1], p[2]
    qx, qy, qz = q[0], q[1], q[2]
    vx, vy, vz = v[0], v[1], v[2]
    w0, w1, w2 = w[0], w[1], w[2]
    c = chassis["C_m_w"]
    for i in range(4):
        hx, hy, hz = hp_m[i, 0], hp_m[i, 1], hp_m[i, 2]
        x = px + c[0, 0] * hx + c[0, 1] * hy + c[0, 2] * hz
        y = py + c[1, 0] * hx + c[1, 1] * hy + c[1, 2] * hz
        z = pz + c[2, 0] * hx + c[2, 1] * hy + c[2, 2] * hz
        p_hp_w[i, 0], p_hp_w[i, 1], p_hp_w[i, 2] = x, y, z
        rx, ry, rz = x - qx, y - qy, z - qz  # CoM -> hardpoint
        v_hp_w[i, 0] = vx + w1 * rz - w2 * ry
        v_hp_w[i, 1] = vy + w2 * rx - w0 * rz
        v_hp_w[i, 2] = vz + w0 * ry - w1 * rx


@jit
def wheels_step(
    chassis,
    hp_m,
    route_rows,
    h,
    L,
    road,
    grades,
    bumps,
    waves,  # type: ignore[no-untyped-def]
    patches,
    pmeta,
    ptab,
    n_steps,
    ray_len,
    s_hint,
    wheel_tab,
    car_tab,
    omega,
    kappa,
    tan_alpha,
    throttle,
    brake,
    steer,
    dt,
    extra_force_w,
    ray,
    out,
):
    """Everything of one physics step between reading the chassis and applying forces.

    chassis (0-d CHASSIS_DTYPE) the chassis record; hp_m (4, 3) hardpoints in m;
    route_rows, h, L the route table; road ... ptab, n_steps the terrain kernel
    tables and Newton steps; ray_len m the suspension ray; s_hint (4,) the rays' route
    distances last step; wheel_tab, car_tab the vehicle tables; omega, kappa, tan_alpha
    (4,) wheel states; throttle, brake, steer the commands; dt s; extra_force_w (3,) N at
    the CoM (gust). Fills ``ray`` (4,) RAY_DTYPE and ``out`` (0-d STEP_DTYPE). Returns
    False, with only the hardpoints filled, when a ray needs the general ray cast
    (``Terrain.ray_cast``).
    """
    ch = chassis[()]
    o = out[()]
    p_hp = o["hp"]
    v_hp = o["v_hp"]
    hardpoints_w(ch, hp_m, p_hp, v_hp)
    C = ch["C_m_w"]
    down = np.empty((4, 3))  # rays along -z_m
    for i in range(4):
        down[i, 0] = -C[0, 2]
        down[i, 1] = -C[1, 2]
        down[i, 2] = -C[2, 2]
    if not ray_cast_road(
        p_hp,
        down,
        ray_len,
        s_hint,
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
        ray,
    ):
        return False
    hit = ray["hit"] != 0.0
    dist = np.ascontiguousarray(ray["dist"])
    normal_w = np.ascontiguousarray(ray["normal"])
    mu = np.ascontiguousarray(ray["mu"])
    C_m_w = np.ascontiguousarray(C)
    om = ch["omega_w"]
    wheel = o["wheel"]
    wheel_step(
        wheel_tab,
        car_tab,
        C_m_w,
        v_hp,
        hit,
        dist,
        normal_w,
        mu,
        omega,
        kappa,
        tan_alpha,
        throttle,
        brake,
        steer,
        dt,
        True,
        om[0],
        om[1],
        om[2],
        wheel,
    )
    apply = o["apply"]
    force = wheel["force"]
    for i in range(4):
        point = ray[i]["point"]
        for j in range(3):
            apply[i, j] = force[i, j]
            apply[i, 3 + j] = point[j]
    car = car_tab[()]
    v_com, com = ch["v_com_w"], ch["com_w"]
    fx, fy, fz = drag_force_w(car["air_density"], car["drag_area"], v_com[0], v_com[1], v_com[2])
    apply[4, 0] = fx + extra_force_w[0]
    apply[4, 1] = fy + extra_force_w[1]
    apply[4, 2] = fz + extra_force_w[2]
    for j in range(3):
        apply[4, 3 + j] = com[j]
    wrench_about_com(apply, com, o["wrench"])
    return True


def _no_contact_wheels() -> WheelState:
    z = np.zeros(4)
    return WheelState(
        omega=z, load=z, in_contact=np.zeros(4, bool), slip_ratio=z, slip_angle=z, steer=z
    )


class PhysicsSim:
    """The car on the terrain, driven along the route: ``settle()`` then ``step()``.

    ``timing`` accumulates wall time (s) per phase: state (PyBullet read and
    conversion), wheels (the compiled ray casts + wheel model), driver, step (forces,
    stepSimulation, ground tiles), for scripts/bench_physics.py.
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        params: VehicleParams | None = None,
        driver: Driver | None = None,
    ):
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else seed
        rngs = component_rngs(self.seed)
        self.params = params if params is not None else VehicleParams()
        self.route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
        self.terrain = Terrain.from_scenario(
            scenario.terrain, self.route, rngs["terrain"], self.params.track_front
        )
        self.world = World(scenario, self.terrain, self.params)
        self.driver = (
            driver
            if driver is not None
            else Driver.from_scenario(scenario, self.route, self.params)
        )
        self.dt = self.world.dt
        self.t = 0.0
        self.wheels = initial_wheel_dynamics(self.params)
        self.wheel_state = _no_contact_wheels()
        self.last_cmd = _BRAKES_ON
        self._last_contact: Contact | np.ndarray | None = None
        self._hp_m = np.ascontiguousarray(self.world.hardpoints_m, dtype=float)
        self._com_m = np.ascontiguousarray(self.world.com_m, dtype=float)
        self._ray_len = ray_length(self.params)
        self._no_force = np.zeros(3)
        self._s_hint = np.array([self.route.project(hp[:2])[0] for hp in self._hp_w_now()])
        self._profile = self.terrain.profile is not None
        if self._profile:
            self._cover_profile()
        self.timing = dict.fromkeys(("state", "wheels", "driver", "step"), 0.0)
        self.timing_enabled = False
        self.state = self._read_state()

    def _cover_profile(self) -> None:
        """Keep the road profile's kernel window over the rays (a few float compares a
        step; a rebuild about every 100 m)."""
        s = self._s_hint
        self.terrain.cover_profile(float(s.min()), float(s.max()))

    def _hp_w_now(self) -> np.ndarray:
        pos, q, _, _ = self.world.read_com()
        C = C_from_quat_xyzw(q)
        return np.asarray(pos) - C @ self.world.com_m + self._hp_m @ C.T

    def _read_state(self) -> ChassisState:
        """Read PyBullet's CoM state and convert it to the m origin
        (:func:`chassis_from_com`); the buffer also keeps the CoM values for the next
        step's hardpoint velocities. The state's arrays are views of a fresh buffer."""
        pos, q, v, w = self.world.read_com()
        buf = np.empty((), CHASSIS_DTYPE)
        chassis_from_com(pos, q, v, w, self._com_m, buf)
        self._chassis = buf
        self._com_w = pos
        return ChassisState(
            t=self.t,
            p_w=buf["p_w"],
            v_w=buf["v_w"],
            C_m_w=buf["C_m_w"],
            omega_wm_m=buf["omega_wm_m"],
            wheels=self.wheel_state,
        )

    def settle(self) -> ChassisState:
        """Run ``physics.settle_s`` with the brakes on, then set t = 0 (not recorded)."""
        n = round(self.scenario.physics.settle_s / self.dt)
        self.t = -n * self.dt
        self.state = self._read_state()
        for _ in range(n):
            self._advance(_BRAKES_ON)
        self.t = 0.0
        self.world.t = 0.0
        self.driver.reset()
        self.state = self._read_state()
        return self.state

    def step(self) -> ChassisState:
        """One physics step from the current state; returns the state at the new time."""
        st = self.state
        if self.timing_enabled:
            t0 = time.perf_counter()
            cmd = self.driver.commands(self.t, st)
            gust = self.driver.chassis_force_w(self.t, st)
            self.timing["driver"] += time.perf_counter() - t0
        else:
            cmd = self.driver.commands(self.t, st)
            gust = self.driver.chassis_force_w(self.t, st)
        return self._advance(cmd, gust)

    def _advance(self, cmd: Commands, extra_force_w: np.ndarray | None = None) -> ChassisState:
        timed = self.timing_enabled
        clock = time.perf_counter
        t0 = clock() if timed else 0.0
        p, wd = self.params, self.wheels
        route, terrain = self.route, self.terrain
        extra = self._no_force if extra_force_w is None else extra_force_w
        out = np.empty((), STEP_DTYPE)
        ray = np.empty(4, RAY_DTYPE)
        if self._profile:
            self._cover_profile()
        if wheels_step(
            self._chassis,
            self._hp_m,
            route.table,
            route.spacing_m,
            route.length_m,
            *terrain.kernel_tables,
            terrain.fast_ray_newton_steps,
            self._ray_len,
            self._s_hint,
            p.wheel_table,
            p.car_table,
            wd.omega,
            wd.kappa,
            wd.tan_alpha,
            float(cmd.throttle),
            float(cmd.brake),
            float(cmd.steer),
            self.dt,
            extra,
            ray,
            out,
        ):
            self._s_hint = ray["s"].copy()  # contiguous: one compiled signature
            self._last_contact = ray  # a Contact only when asked for (last_contact)
            _, self.wheels, self.wheel_state = wheel_outputs(out["wheel"])
        else:
            self._advance_general(cmd, extra, out)
        self.last_cmd = cmd
        self._out = out
        t1 = clock() if timed else 0.0
        world = self.world
        world.apply_wrench(out["wrench"], self._com_w)
        world.step(self.state.p_w[:2])
        self.t += self.dt
        t2 = clock() if timed else 0.0
        self.state = self._read_state()
        if timed:
            t3 = clock()
            tm = self.timing
            tm["wheels"] += t1 - t0
            tm["step"] += t2 - t1
            tm["state"] += t3 - t2
        return self.state

    def _advance_general(self, cmd: Commands, extra_force_w: np.ndarray, out: np.ndarray) -> None:
        """The wheels of a step whose rays left the compiled fast path: the general
        ``Terrain.ray_cast`` and :func:`wheel_forces` (``out`` holds the hardpoints);
        fills ``apply`` and ``wrench`` of ``out``."""
        p_hp = out["hp"]
        v_hp = out["v_hp"]
        C = self.state.C_m_w
        down = np.tile(-C[:, 2], (4, 1))  # rays along -z_m
        hit, dist, point, normal, mu = self.terrain.ray_cast(
            p_hp, down, self._ray_len, self._s_hint
        )
        self._s_hint = self.terrain.last_ray_s
        contact = Contact(hit=hit, distance=dist, point_w=point, normal_w=normal, mu=mu)
        self._last_contact = contact
        ch = self._chassis
        omega_w = ch["omega_w"]
        force_w, self.wheels, self.wheel_state = wheel_forces(
            self.params, C, v_hp, contact, self.wheels, cmd, self.dt, omega_w
        )
        f_body = resistance_force_w(self.params, ch["v_com_w"])
        apply = out["apply"]
        apply[:4, :3], apply[:4, 3:] = force_w, point
        apply[4, :3] = f_body + extra_force_w
        apply[4, 3:] = ch["com_w"]
        wrench_about_com(apply, ch["com_w"], out["wrench"])

    @property
    def last_wrench_w(self) -> np.ndarray:
        """(6,) the force (N) and torque about the CoM (N m), w, applied in the last step
        (wheels, drag and extra force together)."""
        return self._out["wrench"].copy()

    @property
    def last_contact(self) -> Contact | None:
        """The ray casts of the last step (None before the first)."""
        c = self._last_contact
        if c is None or isinstance(c, Contact):
            return c
        hit, dist, point, normal, mu = ray_outputs(c)
        return Contact(hit=hit, distance=dist, point_w=point, normal_w=normal, mu=mu)

    def close(self) -> None:
        self.world.close()
