"""The physics loop: chassis state -> ray casts -> wheel forces -> PyBullet step.

:class:`PhysicsSim` owns the route, the terrain, the PyBullet world, the vehicle
parameters and wheel states, and the driver. One master seed is split with
``numpy.random.SeedSequence`` into per-component generators, so adding a component
never changes another's random numbers.

Per step, everything between two PyBullet calls is one compiled kernel: the massless-wheel
car's :func:`vehiclesim.physics.massless_step.wheels_step` by default, the realism
switches' :func:`vehiclesim.physics.car_step.car_step` when a scenario asks for them.
When a ray leaves the fast path the step falls back to ``Terrain.ray_cast`` and
``wheel_forces`` (the same maths, numpy around it).
"""

from __future__ import annotations

import time

import numpy as np

from vehiclesim.physics.body_contact import BodyContact, box_points_m
from vehiclesim.physics.buffers import FreshBuffers
from vehiclesim.physics.car_step import (
    EXT_DTYPE,
    ExtendedCar,
    car_forces,
    car_step,
    vehicle_params,
    wants_extended,
)
from vehiclesim.physics.chassis_kernels import (
    CHASSIS_DTYPE,
    chassis_from_com,
    wrench_about_com,
)
from vehiclesim.physics.driver import Driver
from vehiclesim.physics.massless_step import STEP_DTYPE, wheels_step
from vehiclesim.physics.road_kernels import RAY_DTYPE, ray_outputs
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.terrain import Terrain
from vehiclesim.physics.vehicle import (
    Commands,
    Contact,
    VehicleParams,
    initial_wheel_dynamics,
    ray_length,
    resistance_force_w,
    wheel_forces,
    wheel_outputs,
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


def route_and_terrain(
    scenario: Scenario, seed: int, params: VehicleParams
) -> tuple[RoutePath, Terrain]:
    """The route and the terrain a :class:`PhysicsSim` of ``scenario`` and ``seed`` drives
    on (the terrain's roughness drawn from the seed's terrain generator); ``params``
    after :func:`vehicle_params`."""
    route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
    rng = component_rngs(seed)["terrain"]
    return route, Terrain.from_scenario(scenario.terrain, route, rng, params.track_front)


def _no_contact_wheels() -> WheelState:
    z = np.zeros(4)
    return WheelState(
        omega=z, load=z, in_contact=np.zeros(4, bool), slip_ratio=z, slip_angle=z, steer=z
    )


class PhysicsSim:
    """The car on the terrain, driven along the route: ``settle()`` then ``step()``.

    ``timing`` accumulates wall time (s) per phase: state (PyBullet read and
    conversion), wheels (the compiled ray casts + wheel model), driver, step (forces,
    stepSimulation), for scripts/bench_physics.py.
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
        self.params = vehicle_params(scenario, params if params is not None else VehicleParams())
        self.route, self.terrain = route_and_terrain(scenario, self.seed, self.params)
        self.ext = ExtendedCar(scenario, self.params) if wants_extended(scenario) else None
        body = self.ext.body(self.params) if self.ext is not None else None
        self.world = World(scenario, self.terrain, self.params, body=body)
        if self.ext is not None:
            self.ext.set_body_com(self.world.com_m)
        self.driver = (
            driver
            if driver is not None
            else Driver.from_scenario(scenario, self.route, self.params, seed=self.seed)
        )
        self.dt = self.world.dt
        self.t = 0.0
        self.wheels = initial_wheel_dynamics(self.params)
        self.wheel_state = _no_contact_wheels()
        self.last_cmd = _BRAKES_ON
        self._last_contact: Contact | np.ndarray | None = None
        # each step's kernel outputs in new memory (the states returned are views of it)
        self._chassis_bufs = FreshBuffers(CHASSIS_DTYPE)
        self._out_bufs = FreshBuffers(STEP_DTYPE if self.ext is None else EXT_DTYPE)
        self._ray_bufs = FreshBuffers(RAY_DTYPE, (4,))
        self._hp_m = np.ascontiguousarray(self.world.hardpoints_m, dtype=float)
        self._com_m = np.ascontiguousarray(self.world.com_m, dtype=float)
        self._ray_len = self.ext.ray_length if self.ext is not None else ray_length(self.params)
        self._no_force = np.zeros(3)
        self._s_hint = np.array([self.route.project(hp[:2])[0] for hp in self._hp_w_now()])
        frame_m, half = self.world.collision_box_m
        points_m = box_points_m(np.asarray(frame_m), np.asarray(half))
        self.body_contact = BodyContact(
            self.terrain,
            points_m,
            np.full(len(points_m), float(self._s_hint.mean())),
        )
        self._profile = self.terrain.profile is not None
        if self._profile:
            self._cover_profile()
        self.timing = dict.fromkeys(("state", "wheels", "driver", "step"), 0.0)
        self.timing_enabled = False
        self.state = self._read_state()

    def _cover_profile(self) -> None:
        """Keep the road profile's kernel window over the rays (a few float compares a
        step; a rebuild about every 100 m)."""
        # plain floats: numpy's min and max of the four took a tenth of a physics step
        s = self._s_hint.tolist()
        self.terrain.cover_profile(min(s), max(s))

    def _hp_w_now(self) -> np.ndarray:
        pos, q, _, _ = self.world.read_com()
        C = C_from_quat_xyzw(q)
        return np.asarray(pos) - C @ self.world.com_m + self._hp_m @ C.T

    def _read_state(self) -> ChassisState:
        """Read PyBullet's CoM state and convert it to the m origin
        (:func:`chassis_from_com`); the buffer also keeps the CoM values for the next
        step's hardpoint velocities. The state's arrays are views of a fresh buffer."""
        pos, q, v, w = self.world.read_com()
        buf = self._chassis_bufs.take()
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
        extra = self._no_force if extra_force_w is None else extra_force_w
        if self._profile:
            self._cover_profile()
        if self.ext is not None:
            out = self._advance_ext(cmd, extra)
        else:
            out = self._advance_massless(cmd, extra)
        ch = self._chassis
        body = self.body_contact.wrench(
            ch["p_w"], ch["v_w"], ch["C_m_w"], ch["omega_wm_m"], ch["com_w"]
        )
        if body is not None:
            out["wrench"] += body
        self.last_cmd = cmd
        self._out = out
        t1 = clock() if timed else 0.0
        world = self.world
        world.apply_wrench(out["wrench"], self._com_w)
        world.step()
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

    def _advance_massless(self, cmd: Commands, extra: np.ndarray) -> np.ndarray:
        """The wheels of one step with massless wheels (the default car)."""
        p, wd = self.params, self.wheels
        route, terrain = self.route, self.terrain
        out = self._out_bufs.take()
        ray = self._ray_bufs.take()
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
        return out

    def _advance_ext(self, cmd: Commands, extra: np.ndarray) -> np.ndarray:
        """The wheels of one step of the extended car (:mod:`vehiclesim.physics.car_step`)."""
        p, wd, ext = self.params, self.wheels, self.ext
        route, terrain = self.route, self.terrain
        out = self._out_bufs.take()
        ray = self._ray_bufs.take()
        args = (
            p.wheel_table,
            p.car_table,
            ext.corners,
            wd.omega,
            wd.kappa,
            wd.tan_alpha,
            ext.length,
            ext.rate,
            ext.v_hp_prev,
            ext.have_prev,
            ext.settings,
            ext.control,
            ext.brake_torque,
            ext.in_contact,
            float(cmd.throttle),
            float(cmd.brake),
            float(cmd.steer),
            self.dt,
            self.world.g,
            extra,
            ext.pt_params,
            ext.pt_state,
        )
        if car_step(
            self._chassis,
            self._hp_m,
            route.table,
            route.spacing_m,
            route.length_m,
            *terrain.kernel_tables,
            terrain.fast_ray_newton_steps,
            self._ray_len,
            self._s_hint,
            *args,
            ray,
            out,
        ):
            self._s_hint = ray["s"].copy()
        else:
            # General ray cast (numpy), then the same forces.
            C = self.state.C_m_w
            down = np.tile(-C[:, 2], (4, 1))
            hit, dist, point, normal, mu = terrain.ray_cast(
                out["hp"], down, self._ray_len, self._s_hint
            )
            self._s_hint = terrain.last_ray_s
            ray["hit"], ray["dist"], ray["point"] = hit, dist, point
            ray["normal"], ray["mu"], ray["s"] = normal, mu, self._s_hint
            car_forces(self._chassis, *args, ray, out)
        self._last_contact = ray
        co = out["corner"]
        ext.length, ext.rate = co["length"].copy(), co["rate"].copy()
        ext.v_hp_prev = out["v_hp"].copy()
        ext.have_prev = True
        _, self.wheels, self.wheel_state = wheel_outputs(out["wheel"])
        ext.in_contact = out["wheel"]["in_contact"].copy()
        return out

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
