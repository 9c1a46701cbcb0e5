"""The car body on the ground: a compliant underbody and bumper contact.

When a landing, a rollover or a bottomed suspension brings the body down onto the road,
a real car touches it with plastic bumpers, the sills and the floor pan: parts that give
by centimetres and slide. PyBullet's rigid box-on-heightfield contact instead resolved a
nose-down landing on trajectory 3's kicker as a 200 g stop (the box's front face taken
as the contact normal, the car halted from 14.6 to 2 m/s in 0.1 s). Here the body is the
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

from dataclasses import dataclass

import numpy as np

POINT_STIFFNESS_N_PER_M = 2.0e5
POINT_DAMPING_N_S_PER_M = 1.0e4
SLIDING_FRICTION = 0.4
STICK_SPEED_MPS = 0.05  # friction regularised below this sliding speed
RECAST_CLEARANCE_M = 0.12  # the terrain is cast for again when a point comes this close
RECAST_STEPS = 8  # ... and at least every this many steps (the road moves under the car)
RAY_RISE_M = 0.5  # the downward ray starts this far above a point (finds penetration)


def box_points_m(centre_m: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The body's contact points (12, 3) in m: the box's 8 corners, then the midpoints of
    its 4 bottom edges (the bumpers' and sills' lowest lines)."""
    c, h = np.asarray(centre_m, dtype=float), np.asarray(half, dtype=float)
    signs = np.array([(sx, sy, sz) for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    corners = c + signs * h
    bottom = c - np.array([0.0, 0.0, h[2]])
    edges = bottom + np.array([[h[0], 0, 0], [-h[0], 0, 0], [0, h[1], 0], [0, -h[1], 0]])
    return np.vstack([corners, edges])


def contact_wrench(
    points_w: np.ndarray,
    velocities_w: np.ndarray,
    ground_w: np.ndarray,
    normals_w: np.ndarray,
    com_w: np.ndarray,
) -> tuple[np.ndarray, int]:
    """The ground's force on the body as a wrench about the CoM, and the number of
    points in contact.

    points_w, velocities_w (k, 3): the body points and their velocities; ground_w,
    normals_w (k, 3): the terrain point under each and its unit normal (up). A point is
    in contact when it is below the terrain along the normal; the normal force
    ``k d - c v_n`` only pushes; friction opposes the sliding velocity, at most
    ``mu N``. Returns ``(wrench (6,) = (F_w, torque about com_w), n_contact)``."""
    depth = np.einsum("ij,ij->i", ground_w - points_w, normals_w)
    touching = depth > 0.0
    wrench = np.zeros(6)
    n = int(touching.sum())
    if n == 0:
        return wrench, 0
    p, v, nrm, d = points_w[touching], velocities_w[touching], normals_w[touching], depth[touching]
    v_n = np.einsum("ij,ij->i", v, nrm)
    push = np.maximum(POINT_STIFFNESS_N_PER_M * d - POINT_DAMPING_N_S_PER_M * v_n, 0.0)
    v_t = v - v_n[:, None] * nrm
    slide = np.sqrt(np.einsum("ij,ij->i", v_t, v_t) + STICK_SPEED_MPS**2)
    f = push[:, None] * nrm - (SLIDING_FRICTION * push / slide)[:, None] * v_t
    wrench[:3] = f.sum(axis=0)
    wrench[3:] = np.cross(p - np.asarray(com_w, dtype=float), f).sum(axis=0)
    return wrench, n


@dataclass
class BodyContact:
    """The body's contact with the terrain, step by step (a thin shell over
    :func:`contact_wrench`). ``terrain``: a :class:`~vehiclesim.physics.terrain.Terrain`;
    ``points_m`` (k, 3) from :func:`box_points_m`; ``s_hint`` (k,) route distances near
    the points.

    The terrain is cast for only when a point may be near it (estimated clearance below
    :data:`RECAST_CLEARANCE_M`) and every :data:`RECAST_STEPS` steps, so a car on its
    wheels pays a few matrix products a step."""

    terrain: object
    points_m: np.ndarray
    s_hint: np.ndarray
    ground_z: np.ndarray | None = None
    steps_since_cast: int = RECAST_STEPS
    contacts: int = 0  # points in contact at the last step
    steps_in_contact: int = 0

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
        pts = p_w + self.points_m @ C_m_w.T
        self.steps_since_cast += 1
        if (
            self.ground_z is not None
            and self.steps_since_cast < RECAST_STEPS
            and (pts[:, 2] - self.ground_z).min() > RECAST_CLEARANCE_M
        ):
            self.contacts = 0
            return None
        down = np.zeros_like(pts)
        down[:, 2] = -1.0
        origins = pts + np.array([0.0, 0.0, RAY_RISE_M])
        hit, _, ground, normal, _ = self.terrain.ray_cast(
            origins, down, 2.0 * RAY_RISE_M + 1.0, self.s_hint
        )
        self.s_hint = self.terrain.last_ray_s
        self.steps_since_cast = 0
        self.ground_z = np.where(hit, ground[:, 2], -np.inf)
        if not hit.any():
            self.contacts = 0
            return None
        vel = v_w + np.cross(omega_wm_m, self.points_m) @ C_m_w.T
        wrench, n = contact_wrench(pts[hit], vel[hit], ground[hit], normal[hit], com_w)
        self.contacts = n
        if n == 0:
            return None
        self.steps_in_contact += 1
        return wrench
