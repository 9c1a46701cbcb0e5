"""The physics loop: chassis state -> ray casts -> wheel forces -> PyBullet step.

:class:`PhysicsSim` owns the route, the terrain, the PyBullet world, the vehicle
parameters and wheel states, and the driver. One master seed is split with
``numpy.random.SeedSequence`` into per-component generators, so adding a component
never changes another's random numbers.
"""

from __future__ import annotations

import time

import numpy as np

from vehiclesim.driver import Driver
from vehiclesim.route import RoutePath
from vehiclesim.scenario import Scenario
from vehiclesim.terrain import Terrain
from vehiclesim.truth_types import ChassisState, WheelState
from vehiclesim.vehicle import (
    Commands,
    Contact,
    VehicleParams,
    initial_wheel_dynamics,
    ray_length,
    resistance_force_w,
    wheel_forces,
)
from vehiclesim.world import C_from_quat_xyzw, World

# Order of the child seeds of the master SeedSequence: append, never reorder.
SEED_COMPONENTS = ("terrain", "spare")
_BRAKES_ON = Commands(throttle=0.0, brake=1.0, steer=0.0)


def component_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators per component from one master seed."""
    children = np.random.SeedSequence(seed).spawn(len(SEED_COMPONENTS))
    return {name: np.random.default_rng(ss) for name, ss in zip(SEED_COMPONENTS, children)}


def _no_contact_wheels() -> WheelState:
    z = np.zeros(4)
    return WheelState(omega=z, load=z, in_contact=np.zeros(4, bool), slip_ratio=z,
                      slip_angle=z, steer=z)


class PhysicsSim:
    """The car on the terrain, driven along the route: ``settle()`` then ``step()``.

    ``timing`` accumulates wall time (s) per phase: state, raycast, driver, vehicle,
    step (for scripts/bench_physics.py).
    """

    def __init__(self, scenario: Scenario, seed: int | None = None,
                 params: VehicleParams | None = None, driver: Driver | None = None):
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else seed
        rngs = component_rngs(self.seed)
        self.params = params if params is not None else VehicleParams()
        self.route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
        self.terrain = Terrain.from_scenario(scenario.terrain, self.route, rngs["terrain"])
        self.world = World(scenario, self.terrain, self.params)
        self.driver = driver if driver is not None else Driver.from_scenario(
            scenario, self.route, self.params)
        self.dt = self.world.dt
        self.t = 0.0
        self.wheels = initial_wheel_dynamics(self.params)
        self.wheel_state = _no_contact_wheels()
        self.last_cmd = _BRAKES_ON
        self.last_contact: Contact | None = None
        self._hp_m = self.world.hardpoints_m
        self._hp_list = [tuple(r) for r in self._hp_m.tolist()]
        self._com_m = tuple(self.world.com_m.tolist())
        self._ray_len = ray_length(self.params)
        self._s_hint = np.array([self.route.project(hp[:2])[0] for hp in self._hp_w_now()])
        self.timing = dict.fromkeys(("state", "raycast", "driver", "vehicle", "step"), 0.0)
        self.timing_enabled = False
        self.state = self._read_state()

    def _hp_w_now(self) -> np.ndarray:
        pos, q, _, _ = self.world.read_com()
        C = C_from_quat_xyzw(q)
        return np.asarray(pos) - C @ self.world.com_m + self._hp_m @ C.T

    def _read_state(self) -> ChassisState:
        """Read PyBullet's CoM state and convert it to the m origin, in plain floats
        (the same maths as :func:`vehiclesim.world.m_origin_from_com`, ~10x cheaper than
        numpy on 3-vectors); keeps the CoM values for the next step's wheel velocities."""
        pos, q, v, w = self.world.read_com()
        x, y, z, s = q
        c00, c01, c02 = 1 - 2 * (y * y + z * z), 2 * (x * y - s * z), 2 * (x * z + s * y)
        c10, c11, c12 = 2 * (x * y + s * z), 1 - 2 * (x * x + z * z), 2 * (y * z - s * x)
        c20, c21, c22 = 2 * (x * z - s * y), 2 * (y * z + s * x), 1 - 2 * (x * x + y * y)
        self._C_rows = ((c00, c01, c02), (c10, c11, c12), (c20, c21, c22))
        cx, cy, cz = self._com_m
        r0 = c00 * cx + c01 * cy + c02 * cz  # m origin -> CoM, in w
        r1 = c10 * cx + c11 * cy + c12 * cz
        r2 = c20 * cx + c21 * cy + c22 * cz
        w0, w1, w2 = w
        self._pos, self._vel, self._w = pos, v, w
        p_m = (pos[0] - r0, pos[1] - r1, pos[2] - r2)
        self._p_m = p_m
        C = np.array(self._C_rows)
        return ChassisState(
            t=self.t,
            p_w=np.array(p_m),
            v_w=np.array((v[0] - (w1 * r2 - w2 * r1), v[1] - (w2 * r0 - w0 * r2),
                          v[2] - (w0 * r1 - w1 * r0))),
            C_m_w=C,
            omega_wm_m=np.array((c00 * w0 + c10 * w1 + c20 * w2, c01 * w0 + c11 * w1 + c21 * w2,
                                 c02 * w0 + c12 * w1 + c22 * w2)),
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
            self.timing["driver"] += time.perf_counter() - t0
        else:
            cmd = self.driver.commands(self.t, st)
        gust = self.driver.chassis_force_w(self.t, st)
        return self._advance(cmd, gust)

    def _advance(self, cmd: Commands, extra_force_w: np.ndarray | None = None) -> ChassisState:
        timed = self.timing_enabled
        clock = time.perf_counter
        t0 = clock() if timed else 0.0
        st = self.state
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = self._C_rows
        px, py, pz = self._p_m
        qx, qy, qz = self._pos
        vx, vy, vz = self._vel
        w0, w1, w2 = self._w
        hp, v_hp = [], []
        for hx, hy, hz in self._hp_list:
            x = px + c00 * hx + c01 * hy + c02 * hz
            y = py + c10 * hx + c11 * hy + c12 * hz
            z = pz + c20 * hx + c21 * hy + c22 * hz
            hp.append((x, y, z))
            rx, ry, rz = x - qx, y - qy, z - qz  # CoM -> hardpoint
            v_hp.append((vx + w1 * rz - w2 * ry, vy + w2 * rx - w0 * rz, vz + w0 * ry - w1 * rx))
        down = ((-c02, -c12, -c22),) * 4  # rays along -z_m
        hit, dist, point, normal, mu = self.terrain.ray_cast(
            np.array(hp), np.array(down), self._ray_len, self._s_hint)
        self._s_hint = self.terrain.last_ray_s
        contact = Contact(hit=hit, distance=dist, point_w=point, normal_w=normal, mu=mu)
        C = st.C_m_w
        omega_w = np.array(self._w)
        t1 = clock() if timed else 0.0
        force_w, self.wheels, self.wheel_state = wheel_forces(
            self.params, C, np.array(v_hp), contact, self.wheels, cmd, self.dt, omega_w)
        f_body = resistance_force_w(self.params, np.array(self._vel))
        if extra_force_w is not None:
            f_body = f_body + extra_force_w
        t2 = clock() if timed else 0.0
        world = self.world
        world.apply_forces(force_w, point)
        world.apply_chassis_force(f_body, self._pos)
        world.step(st.p_w[:2])
        self.t += self.dt
        t3 = clock() if timed else 0.0
        self.last_cmd, self.last_contact = cmd, contact
        self.state = self._read_state()
        if timed:
            t4 = clock()
            tm = self.timing
            tm["raycast"] += t1 - t0
            tm["vehicle"] += t2 - t1
            tm["step"] += t3 - t2
            tm["state"] += t4 - t3
        return self.state

    def close(self) -> None:
        self.world.close()
