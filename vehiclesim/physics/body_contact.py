"""The car body on the ground: a compliant underbody and bumper contact.

When a landing, a rollover or a bottomed suspension brings the body down onto the road,
a real car touches it with plastic bumpers, the sills and the floor pan: parts that give
by centimetres and slide. PyBullet's rigid box on its 2 m heightfield tile instead turned a
10 deg nose-down landing on trajectory 3's kicker into a 200 g stop (from 14.6 to 2 m/s
in 0.1 s) and gave 3-4 g forward spikes on milder ones. Here the body is the
collision box's 8 corners and the midpoints of its 4 bottom edges; each point that is
below the terrain pushes along the terrain's normal with a spring-damper and slides with
Coulomb friction, regularised near zero speed. Frames: w world (ENU at the origin), m
vehicle (x right, y forward, z up, origin the rear axle centre); SI units.

The constants are a plastic bumper and a steel floor on asphalt, not measured values of
a particular car: a point rate of 200 kN/m (a bumper cover and its foam give ~2 cm
under a car's weight), damping of 10 kN s/m a point (about critical for a quarter of the
car on that spring) and a sliding friction of 0.4 (plastic and steel on asphalt,
0.3-0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from compiled import jit
from vehiclesim.physics.road_kernels import RAY_DTYPE, ray_cast_road
from vehiclesim.physics.terrain import Terrain

POINT_STIFFNESS_N_PER_M = 2.0e5
POINT_DAMPING_N_S_PER_M = 1.0e4
SLIDING_FRICTION = 0.4
STICK_SPEED_MPS = 0.05  # friction regularised below this sliding speed
RECAST_CLEARANCE_M = 0.12  # the terrain is cast for again when a point comes this close
RECAST_STEPS = 8  # ... and at least every this many steps (the road moves under the car)
RAY_RISE_M = 0.5  # the downward ray starts this far above a point (finds penetration)
RAY_LENGTH_M = 2.0 * RAY_RISE_M + 1.0


def box_points_m(centre_m: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The body's contact points (12, 3) in m: the box's 8 corners, then the midpoints of
    its 4 bottom edges (the bumpers' and sills' lowest lines)."""
    c, h = np.asarray(centre_m, dtype=float), np.asarray(half, dtype=float)
    signs = np.array([(sx, sy, sz) for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    corners = c + signs * h
    bottom = c - np.array([0.0, 0.0, h[2]])
    edges = bottom + np.array([[h[0], 0, 0], [-h[0], 0, 0], [0, h[1], 0], [0, -h[1], 0]])
    return np.vstack([corners, edges])


@jit
def _point_force(p, v, ground, n, com, wrench):  # type: ignore[no-untyped-def]
    """Add the force of one body point (its position p, velocity v, the terrain point
    ground and unit normal n under it, all (3,) w) to wrench (6,) about com; returns
    True when the point is in contact."""
    depth = (ground[0] - p[0]) * n[0] + (ground[1] - p[1]) * n[1] + (ground[2] - p[2]) * n[2]
    if depth <= 0.0:
        return False
    v_n = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    push = POINT_STIFFNESS_N_PER_M * depth - POINT_DAMPING_N_S_PER_M * v_n
    if push <= 0.0:
        return True  # touching but leaving faster than the spring pushes: no pull
    tx, ty, tz = v[0] - v_n * n[0], v[1] - v_n * n[1], v[2] - v_n * n[2]
    k = SLIDING_FRICTION * push / math.sqrt(tx * tx + ty * ty + tz * tz + STICK_SPEED_MPS**2)
    fx, fy, fz = push * n[0] - k * tx, push * n[1] - k * ty, push * n[2] - k * tz
    rx, ry, rz = p[0] - com[0], p[1] - com[1], p[2] - com[2]
    wrench[0] += fx
    wrench[1] += fy
    wrench[2] += fz
    wrench[3] += ry * fz - rz * fy
    wrench[4] += rz * fx - rx * fz
    wrench[5] += rx * fy - ry * fx
    return True


@jit
def contact_wrench(points_w, velocities_w, ground_w, normals_w, com_w, wrench):  # type: ignore[no-untyped-def]
    """The ground's force on the body as a wrench about the CoM; returns the number of
    points in contact.

    points_w, velocities_w (k, 3): the body points and their velocities; ground_w,
    normals_w (k, 3): the terrain point under each and its unit normal (up); fills
    ``wrench`` (6,) = (F_w, torque about com_w). A point is in contact when it is below
    the terrain along the normal; the normal force ``k d - c v_n`` only pushes;
    friction opposes the sliding velocity, at most ``mu N``."""
    for j in range(6):
        wrench[j] = 0.0
    n = 0
    for i in range(points_w.shape[0]):
        if _point_force(points_w[i], velocities_w[i], ground_w[i], normals_w[i], com_w, wrench):
            n += 1
    return n


@jit
def body_points_w(points_m, p_w, C_m_w, v_w, omega_m, pts, vel):  # type: ignore[no-untyped-def]
    """The body points (k, 3) and their velocities in w, from the m origin's position
    p_w, velocity v_w, attitude C_m_w and angular rate omega_m (in m)."""
    for i in range(points_m.shape[0]):
        r0, r1, r2 = points_m[i, 0], points_m[i, 1], points_m[i, 2]
        u0 = omega_m[1] * r2 - omega_m[2] * r1
        u1 = omega_m[2] * r0 - omega_m[0] * r2
        u2 = omega_m[0] * r1 - omega_m[1] * r0
        for a in range(3):
            pts[i, a] = p_w[a] + C_m_w[a, 0] * r0 + C_m_w[a, 1] * r1 + C_m_w[a, 2] * r2
            vel[i, a] = v_w[a] + C_m_w[a, 0] * u0 + C_m_w[a, 1] * u1 + C_m_w[a, 2] * u2


@jit
def body_contact_step(  # type: ignore[no-untyped-def]
    points_m,
    p_w,
    v_w,
    C_m_w,
    omega_m,
    com_w,
    ground_z,
    cast_now,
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
    s_hint,
    pts,
    vel,
    origins,
    down,
    ray,
    wrench,
):
    """One step of the body contact, compiled: returns ``(n, cast)``: n the number of
    points in contact (``wrench`` filled), or -1 when the terrain's fast ray cast cannot
    serve a point (the caller casts on the general path); cast True when the terrain was
    cast for (``ground_z`` and ``s_hint`` updated).

    Unless ``cast_now``, the terrain is cast for only when a point's height over the
    terrain seen at the last cast (``ground_z``) is below the recast clearance."""
    body_points_w(points_m, p_w, C_m_w, v_w, omega_m, pts, vel)
    if not cast_now:
        low = np.inf
        for i in range(pts.shape[0]):
            low = min(low, pts[i, 2] - ground_z[i])
        if low > RECAST_CLEARANCE_M:
            return 0, False
    for i in range(pts.shape[0]):
        origins[i, 0], origins[i, 1], origins[i, 2] = pts[i, 0], pts[i, 1], pts[i, 2] + RAY_RISE_M
        down[i, 0], down[i, 1], down[i, 2] = 0.0, 0.0, -1.0
    if not ray_cast_road(
        origins,
        down,
        RAY_LENGTH_M,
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
        return -1, False
    for j in range(6):
        wrench[j] = 0.0
    n = 0
    for i in range(pts.shape[0]):
        r = ray[i]
        s_hint[i] = r["s"]
        if r["hit"] > 0.0:
            ground_z[i] = r["point"][2]
            if _point_force(pts[i], vel[i], r["point"], r["normal"], com_w, wrench):
                n += 1
        else:
            ground_z[i] = -np.inf
    return n, True


@dataclass
class BodyContact:
    """The body's contact with the terrain, step by step (a thin shell over the compiled
    :func:`body_contact_step`). ``points_m`` (k, 3) from :func:`box_points_m`;
    ``s_hint`` (k,) route distances near the points.

    The terrain is cast for only when a point may be near it (its height over the
    terrain of the last cast below :data:`RECAST_CLEARANCE_M`) and every
    :data:`RECAST_STEPS` steps, so a car on its wheels pays one short compiled call a
    step."""

    terrain: Terrain
    points_m: np.ndarray
    s_hint: np.ndarray
    steps_since_cast: int = RECAST_STEPS
    contacts: int = 0  # points in contact at the last step
    steps_in_contact: int = 0
    ground_z: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        k = len(self.points_m)
        self.points_m = np.ascontiguousarray(self.points_m, dtype=float)
        self.s_hint = np.ascontiguousarray(self.s_hint, dtype=float)
        self.ground_z = np.full(k, -np.inf)
        self._pts, self._vel = np.empty((k, 3)), np.empty((k, 3))
        self._origins, self._down = np.empty((k, 3)), np.empty((k, 3))
        self._ray = np.empty(k, RAY_DTYPE)
        self._wrench = np.zeros(6)

    def wrench(
        self,
        p_w: np.ndarray,
        v_w: np.ndarray,
        C_m_w: np.ndarray,
        omega_wm_m: np.ndarray,
        com_w: np.ndarray,
    ) -> np.ndarray | None:
        """The ground's wrench on the body (6,) about com_w this step, None when no point
        touches. p_w, v_w: the m origin's position and velocity; C_m_w; omega_wm_m."""
        self.steps_since_cast += 1
        terrain = self.terrain
        route = terrain.route
        n, cast = body_contact_step(
            self.points_m,
            p_w,
            v_w,
            C_m_w,
            omega_wm_m,
            com_w,
            self.ground_z,
            self.steps_since_cast >= RECAST_STEPS,
            route.table,
            route.spacing_m,
            route.length_m,
            *terrain.kernel_tables,
            terrain.fast_ray_newton_steps,
            self.s_hint,
            self._pts,
            self._vel,
            self._origins,
            self._down,
            self._ray,
            self._wrench,
        )
        if n < 0:
            n, cast = self._general_cast(com_w), True
        if cast:
            self.steps_since_cast = 0
        self.contacts = n
        if n == 0:
            return None
        self.steps_in_contact += 1
        return self._wrench.copy()

    def _general_cast(self, com_w: np.ndarray) -> int:
        """The terrain cast on its general path (off the road among hills), then the
        same forces; the points and velocities are those the kernel just computed."""
        down = np.zeros_like(self._pts)
        down[:, 2] = -1.0
        origins = self._pts + np.array([0.0, 0.0, RAY_RISE_M])
        hit, _, ground, normal, _ = self.terrain.ray_cast(origins, down, RAY_LENGTH_M, self.s_hint)
        self.s_hint = np.ascontiguousarray(self.terrain.last_ray_s, dtype=float)
        self.ground_z = np.where(hit, ground[:, 2], -np.inf)
        return contact_wrench(
            self._pts[hit], self._vel[hit], ground[hit], normal[hit], com_w, self._wrench
        )
