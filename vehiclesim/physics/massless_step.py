"""The physics step of the car with massless wheels (the default): one compiled kernel,
:func:`wheels_step`, does everything between two PyBullet calls (hardpoint kinematics, the
four terrain ray casts, the wheel model, drag, the wrench about the CoM): numpy and
Python floats cost microseconds per operation on 3-vectors, and the physics must run 30x
real time. It reuses the module kernels (:func:`vehiclesim.physics.road_kernels.
ray_cast_road`, :func:`vehiclesim.physics.wheel_kernels.wheel_step`), so the maths exists
once. :class:`vehiclesim.physics.simulation.PhysicsSim` calls it; the realism switches'
step is :mod:`vehiclesim.physics.car_step`.
"""

from __future__ import annotations

import numpy as np

from compiled import jit
from vehiclesim.physics.chassis_kernels import hardpoints_w, wrench_about_com
from vehiclesim.physics.road_kernels import ray_cast_road
from vehiclesim.physics.vehicle import WHEEL_OUT_DTYPE
from vehiclesim.physics.wheel_kernels import drag_force_w, wheel_step

_F8 = np.float64
# The per-step output record of wheels_step (with the RAY_DTYPE rows of the four rays).
STEP_DTYPE = np.dtype(
    [
        ("wheel", WHEEL_OUT_DTYPE),  # vehiclesim.physics.wheel_kernels.wheel_step output
        ("hp", _F8, (4, 3)),  # hardpoints, w
        ("v_hp", _F8, (4, 3)),  # hardpoint velocities, w
        # forces (N) and their points (m), w: the four wheels at their contacts, then
        # drag + extra force at the CoM
        ("apply", _F8, (5, 6)),
        ("wrench", _F8, 6),  # their sum: force (N) and torque about the CoM (N m), w
    ]
)


@jit
def hardpoint_rays(  # type: ignore[no-untyped-def]
    ch,
    hp_m,
    o,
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
    """The start of every car step: the hardpoints' positions and velocities (``o["hp"]``,
    ``o["v_hp"]``, w) from the chassis record ``ch`` and the four suspension rays cast
    from them along -z_m into ``ray`` (arguments as :func:`wheels_step`). False when a
    ray needs the general ray cast (``Terrain.ray_cast``)."""
    p_hp = o["hp"]
    hardpoints_w(ch, hp_m, p_hp, o["v_hp"])
    C = ch["C_m_w"]
    down = np.empty((4, 3))  # rays along -z_m
    for i in range(4):
        down[i, 0] = -C[0, 2]
        down[i, 1] = -C[1, 2]
        down[i, 2] = -C[2, 2]
    return ray_cast_road(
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
    )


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
    if not hardpoint_rays(
        ch,
        hp_m,
        o,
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
    v_hp = o["v_hp"]
    C = ch["C_m_w"]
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
