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
from vehiclesim.world import C_from_quat_xyzw, World, m_origin_from_com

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
        pos, q, v, w = self.world.read_com()
        C = C_from_quat_xyzw(q)
        self._p_com = np.array(pos)
        self._v_com = np.array(v)
        self._omega_w = np.array(w)
        p_w, v_w = m_origin_from_com(self._p_com, self._v_com, self._omega_w, C,
                                     self.world.com_m)
        return ChassisState(t=self.t, p_w=p_w, v_w=v_w, C_m_w=C, omega_wm_m=C.T @ self._omega_w,
                            wheels=self.wheel_state)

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
        C = st.C_m_w
        hp_w = st.p_w + self._hp_m @ C.T
        r = hp_w - self._p_com
        w = self._omega_w
        # omega x r by hand: np.cross costs ~20 us on small arrays.
        v_hp_w = self._v_com + np.column_stack((w[1] * r[:, 2] - w[2] * r[:, 1],
                                                w[2] * r[:, 0] - w[0] * r[:, 2],
                                                w[0] * r[:, 1] - w[1] * r[:, 0]))
        down = np.broadcast_to(-C[:, 2], (4, 3))
        hit, dist, point, normal, mu = self.terrain.ray_cast(hp_w, down, self._ray_len,
                                                             self._s_hint)
        self._s_hint = self.terrain.last_ray_s
        contact = Contact(hit=hit, distance=dist, point_w=point, normal_w=normal, mu=mu)
        t1 = clock() if timed else 0.0
        force_w, self.wheels, self.wheel_state = wheel_forces(
            self.params, C, v_hp_w, contact, self.wheels, cmd, self.dt, self._omega_w)
        f_body = resistance_force_w(self.params, self._v_com)
        if extra_force_w is not None:
            f_body = f_body + extra_force_w
        t2 = clock() if timed else 0.0
        world = self.world
        world.apply_forces(force_w, point)
        world.apply_chassis_force(f_body)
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
