"""Compiled kernels of the chassis kinematics shared by the physics steps: PyBullet's CoM
state to the m origin, the hardpoints' positions and velocities, and the sum of forces
at points as a wrench about the CoM."""

from __future__ import annotations

import numpy as np

from compiled import jit

__all__ = ["CHASSIS_DTYPE", "chassis_from_com", "hardpoints_w", "wrench_about_com"]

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
