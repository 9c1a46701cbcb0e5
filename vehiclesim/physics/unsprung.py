"""Wheels with mass: each corner's vertical dynamics on its tyre spring (pure maths).

With ``unsprung_mass > 0`` a wheel is a point mass ``m_u`` that slides along its strut
(the ray direction ``-z_m`` through the hardpoint), with the spring length ``l`` (hardpoint
to wheel centre) and its rate as states. The chassis body then carries only the sprung
mass (:func:`sprung_body`); the wheel is rigid with the chassis across the strut.

Forces along the strut (``z_m``, up), per wheel:

- tyre: a radial spring and damper on the deflection ``delta = r - (d - l)``, with ``d``
  the ray distance from the hardpoint to the road: ``F_t = k_t delta + c_t d delta/dt``,
  zero when ``delta <= 0`` (the wheel has left the ground) and never pulling; the normal
  load is ``N = F_t / (z_m . n)`` as for the massless strut, so the tyre model
  (:func:`vehiclesim.physics.wheel_kernels.tyre_contact`) is the same;
- suspension (on the wheel downwards, on the chassis upwards): ``F_s = k (l_free - l) -
  c dl/dt + F_arb + F_bump + F_rebound``, the anti-roll bar on the difference of the
  spring lengths, the progressive bump stop ``bump_travel`` above static, a rebound stop
  (``bump_stop_rate``, half-critical damping) ``droop_travel`` below;
- the wheel's weight ``m_u g`` and its inertia.

The wheel's equation along the strut, with ``a_hp`` the hardpoint's acceleration (the
chassis's, from its last step) and ``F_g`` the whole ground reaction:
``d^2l/dt^2 = a_hp . z_m + g z_m[2] - (F_g . z_m - F_s) / m_u``, integrated by a linearised
backward Euler step (the tyre spring gives wheel hop at ``sqrt((k + k_t) / m_u) / 2 pi``,
13 Hz for the default car; the bump stop is stiffer: implicit keeps it stable). The
chassis receives at each corner ``F_s z_m + P (F_g + m_u (g - a_hp))`` with ``P = I -
z_m z_m^T``: the strut force along the strut, the tyre's forces and the wheel's weight
and inertia across it. At rest ``sum F_t = (M_s + 4 m_u) g``: the tyre loads are the
whole car's.

Spring free lengths: the static strut load is the corner's static load less the wheel's
weight, and the static spring length is ``hardpoint_height + delta_0`` (the tyre's static
deflection ``delta_0 = F_z0 / k_t``), so the chassis stands at the massless car's ride
height: the m origin ``wheel_radius`` above the road, level.
"""

from __future__ import annotations

import math

import numpy as np

from align.units import G0
from compiled import jit
from vehiclesim.physics.vehicle import VehicleParams, static_loads
from vehiclesim.physics.wheel_kernels import (
    _ackermann,
    _friction_step,
    strut_lengths,
    strut_load,
    tyre_contact,
)

__all__ = [
    "CORNER_DTYPE",
    "CORNER_OUT_DTYPE",
    "corner_table",
    "initial_corners",
    "sprung_body",
    "unsprung_ray_length",
    "wheel_step_ext",
]

_F8 = np.float64
# Per wheel: the unsprung mass (0: massless, the strut of vehiclesim.physics.vehicle),
# tyre radial stiffness and damping, spring free length, static spring length, bump and
# rebound stop lengths, rebound stop damping.
CORNER_DTYPE = np.dtype(
    [
        (n, _F8)
        for n in (
            "mass",
            "k_tyre",
            "c_tyre",
            "free_length",
            "static_length",
            "len_bump",
            "len_droop",
            "c_rebound",
        )
    ]
)
# What wheel_step_ext returns besides WHEEL_OUT_DTYPE: the corners' new spring lengths
# and rates, the force on the chassis and its point (w).
CORNER_OUT_DTYPE = np.dtype(
    [
        ("length", _F8, 4),
        ("rate", _F8, 4),
        ("chassis_force", _F8, (4, 3)),
        ("point", _F8, (4, 3)),
    ]
)
_A_HP_MAX = 100.0  # m/s^2: a chassis impact on the ground is not the wheel's inertia


def corner_table(params: VehicleParams, mass: float, k_tyre: float, c_tyre: float) -> np.ndarray:
    """(4,) CORNER_DTYPE records of the corners (order fl, fr, rl, rr); read-only."""
    loads = static_loads(params)
    springs = (params.spring_front,) * 2 + (params.spring_rear,) * 2
    rows = []
    for f, k in zip(loads, springs, strict=True):
        if mass > 0.0:
            l0 = params.hardpoint_height + f / k_tyre
            free = l0 + (f - mass * G0) / k
        else:
            l0 = params.hardpoint_height
            free = l0 + f / k
        c_rb = math.sqrt(params.bump_stop_rate * max(mass, 1e-9))  # half critical
        rows.append(
            (
                mass,
                k_tyre,
                c_tyre,
                free,
                l0,
                l0 - params.bump_travel,
                l0 + params.droop_travel,
                c_rb,
            )
        )
    tab = np.array(rows, dtype=CORNER_DTYPE)
    tab.flags.writeable = False
    return tab


def initial_corners(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spring lengths (4,) m at the static length and rates (4,) 0."""
    return np.array(table["static_length"], dtype=float), np.zeros(4)


def unsprung_ray_length(params: VehicleParams, table: np.ndarray) -> float:
    """Ray length (m) from the hardpoint that reaches a wheel at its rebound stop (plus
    5 cm: a tyre is not touching beyond it)."""
    return float(np.max(table["len_droop"])) + params.wheel_radius + 0.05


def sprung_body(params: VehicleParams, table: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(M_s kg, com_m (3,) m, inertia (3,) kg m^2)`` of the chassis without the four
    wheels of the corner ``table`` (:func:`corner_table`) at their static centres: mass
    and CoM by subtraction, the principal moments by the parallel-axis theorem (the
    products of inertia the wheels leave, a few kg m^2 against 550-2800, are dropped)."""
    mass = float(table[0]["mass"])
    com = np.asarray(params.com_m, dtype=float)
    m_total = params.mass
    m_s = m_total - 4.0 * mass
    centres = params.hardpoints_m.copy()
    centres[:, 2] -= np.asarray(table["static_length"])
    com_s = (m_total * com - mass * centres.sum(axis=0)) / m_s
    inertia = np.asarray(params.inertia_m, dtype=float).copy()
    for c in centres:
        d = c - com
        inertia -= mass * (d @ d - d * d)
    d = com_s - com
    inertia -= m_s * (d @ d - d * d)
    return m_s, com_s, inertia


@jit
def wheel_step_ext(  # noqa: C901 (one compiled pass over the four corners: vertical,
    # tyre, spin and the corner's forces on the chassis)
    wheel_tab,
    car_tab,
    corner_tab,
    C_m_w,
    p_hp_w,
    v_hp_w,
    a_hp_w,
    hit,
    dist,
    point_w,
    normal_w,
    mu,
    omega,
    kappa,
    tan_alpha,
    length,
    rate,
    t_drive,
    brake,
    inertia_add,
    steer,
    dt,
    g,
    wx,
    wy,
    wz,
    o,
    co,
):  # type: ignore[no-untyped-def]
    """One physics step of the four wheels with per-wheel drive and brake torques and,
    when ``corner_tab["mass"] > 0``, unsprung masses (else the massless struts of
    :func:`vehiclesim.physics.wheel_kernels.wheel_step`).

    wheel_tab, car_tab, corner_tab: VehicleParams' tables and :func:`corner_table`;
    C_m_w (3, 3); p_hp_w, v_hp_w, a_hp_w (4, 3) the hardpoints' position (m), velocity
    (m/s) and acceleration (m/s^2), w; hit (4,) bool, dist (4,) m, point_w, normal_w
    (4, 3), mu (4,) the ray casts; omega, kappa, tan_alpha (4,) the wheel states;
    length, rate (4,) m, m/s the corners' spring lengths and rates (unused when
    massless); t_drive, brake (4,) N m the wheel torques; inertia_add (4,) kg m^2 the
    spin inertia the driveline adds to each wheel (the engine through a closed clutch);
    steer rad; dt s; g m/s^2
    gravity; (wx, wy, wz) rad/s the chassis rate, w. Fills ``o`` (WHEEL_OUT_DTYPE:
    ``force`` the ground reaction) and ``co`` (CORNER_OUT_DTYPE: the forces on the
    chassis and their points).
    """
    car = car_tab[()]
    r = car["wheel_radius"]
    inertia = car["wheel_inertia"]
    x0, y0, z0 = C_m_w[0, 0], C_m_w[0, 1], C_m_w[0, 2]
    x1, y1, z1 = C_m_w[1, 0], C_m_w[1, 1], C_m_w[1, 2]
    x2, y2, z2 = C_m_w[2, 0], C_m_w[2, 1], C_m_w[2, 2]
    dl, dr = _ackermann(car["max_steer"], car["wheelbase"], car["half_track_front"], steer)
    massive = corner_tab[0]["mass"] > 0.0
    if massive:
        lengths = length
        arb_f = car["anti_roll_front"] * (length[1] - length[0])
        arb_r = car["anti_roll_rear"] * (length[3] - length[2])
        touch = hit
    else:
        lengths, touch, arb_f, arb_r = strut_lengths(car, hit, dist)

    o_omega, o_load, o_sr, o_sa = o["omega"], o["load"], o["slip_ratio"], o["slip_angle"]
    o_kappa, o_ta, o_steer = o["kappa"], o["tan_alpha"], o["steer"]
    o_force, o_contact = o["force"], o["in_contact"]
    c_len, c_rate, c_force, c_point = co["length"], co["rate"], co["chassis_force"], co["point"]
    for i in range(4):
        o_omega[i] = o_load[i] = o_sr[i] = o_sa[i] = o_kappa[i] = o_ta[i] = 0.0
        o_steer[i] = o_contact[i] = o_force[i, 0] = o_force[i, 1] = o_force[i, 2] = 0.0
    o_steer[0], o_steer[1] = dl, dr
    for i in range(4):
        front = i < 2
        sd = math.sin(dl if i == 0 else dr) if front else 0.0
        cd = math.cos(dl if i == 0 else dr) if front else 1.0
        wt = wheel_tab[i]
        ct = corner_tab[i]
        arb = (arb_f if i == 0 else -arb_f) if front else (arb_r if i == 2 else -arb_r)
        n0, n1, n2 = normal_w[i, 0], normal_w[i, 1], normal_w[i, 2]
        v0, v1, v2 = v_hp_w[i, 0], v_hp_w[i, 1], v_hp_w[i, 2]
        zn = z0 * n0 + z1 * n1 + z2 * n2
        zn = zn if zn > 0.1 else 0.1  # noqa: FURB136 (the car on its side)
        fz = 0.0
        li = lengths[i]
        ld = rate[i]
        if touch[i]:
            if massive:
                delta = r - (dist[i] - li)
                if delta > 0.0:
                    d_rate = (v0 * n0 + v1 * n1 + v2 * n2) / zn  # d(dist)/dt
                    ft = ct["k_tyre"] * delta + ct["c_tyre"] * (ld - d_rate)
                    fz = ft / zn if ft > 0.0 else 0.0
            else:
                fz = strut_load(wt, car, li, arb, n0, n1, n2, z0, z1, z2, v0, v1, v2)
        g0 = g1 = g2 = 0.0
        if fz > 0.0:
            g0, g1, g2, w, sr, sa, ka, ta = tyre_contact(
                wt,
                car,
                fz,
                n0,
                n1,
                n2,
                v0,
                v1,
                v2,
                x0,
                x1,
                x2,
                y0,
                y1,
                y2,
                z0,
                z1,
                z2,
                sd,
                cd,
                True,
                wx,
                wy,
                wz,
                dist[i],
                omega[i],
                kappa[i],
                tan_alpha[i],
                mu[i],
                t_drive[i],
                brake[i],
                dt,
                inertia + inertia_add[i],
            )
            o_force[i, 0], o_force[i, 1], o_force[i, 2] = g0, g1, g2
            o_omega[i] = w
            o_load[i] = fz
            o_sr[i] = sr
            o_sa[i] = sa
            o_kappa[i] = ka
            o_ta[i] = ta
            o_contact[i] = 1.0
        else:
            j = inertia + inertia_add[i]
            o_omega[i] = _friction_step(j, j * omega[i] + dt * t_drive[i], dt * brake[i])
        if not massive:
            c_len[i], c_rate[i] = li, 0.0
            for j in range(3):
                c_force[i, j] = o_force[i, j]
                c_point[i, j] = point_w[i, j]
            continue
        _corner_vertical(
            ct,
            car,
            wt,
            i,
            li,
            ld,
            arb,
            fz,
            g0,
            g1,
            g2,
            a_hp_w,
            g,
            z0,
            z1,
            z2,
            p_hp_w,
            point_w,
            dt,
            co,
        )


@jit
def _corner_vertical(  # type: ignore[no-untyped-def]
    ct, car, wt, i, li, ld, arb, fz, g0, g1, g2, a_hp_w, g, z0, z1, z2, p_hp_w, point_w, dt, co
):
    """The wheel's strut motion over the step (linearised backward Euler) and the
    corner's force on the chassis, into ``co`` row i (see the module docstring)."""
    m_u = ct["mass"]
    # Suspension force at the start of the step and its derivatives d/dl, d/d(dl/dt).
    k_s = wt["spring"]
    c_s = wt["damper"]
    fs = k_s * (ct["free_length"] - li) - c_s * ld + arb
    dfs_dl = -k_s - (car["anti_roll_front"] if i < 2 else car["anti_roll_rear"])
    dfs_dv = -c_s
    if li < ct["len_bump"]:
        db = ct["len_bump"] - li
        q = db / car["bump_stop_progression"]
        kb = car["bump_stop_rate"]
        fs += kb * db * (1.0 + q * q)
        dfs_dl -= kb * (1.0 + 3.0 * q * q)
    if li > ct["len_droop"]:
        de = li - ct["len_droop"]
        fs -= car["bump_stop_rate"] * de + ct["c_rebound"] * ld
        dfs_dl -= car["bump_stop_rate"]
        dfs_dv -= ct["c_rebound"]
    # Tyre: the ground force along the strut and its derivatives (in contact only).
    fgz = g0 * z0 + g1 * z1 + g2 * z2
    kt = ct["k_tyre"] if fz > 0.0 else 0.0
    cdt = ct["c_tyre"] if fz > 0.0 else 0.0
    a0 = min(max(a_hp_w[i, 0], -_A_HP_MAX), _A_HP_MAX)
    a1 = min(max(a_hp_w[i, 1], -_A_HP_MAX), _A_HP_MAX)
    a2 = min(max(a_hp_w[i, 2], -_A_HP_MAX), _A_HP_MAX)
    a_z = a0 * z0 + a1 * z1 + a2 * z2 + g * z2
    res = m_u * a_z - fgz + fs  # m_u d^2l/dt^2 at the start of the step
    kk = kt - dfs_dl
    cc = cdt - dfs_dv
    dv = dt * (res - kk * dt * ld) / (m_u + dt * cc + dt * dt * kk)
    ld_new = ld + dv
    dlen = dt * ld_new
    fs_new = fs + dfs_dl * dlen + dfs_dv * dv
    co["length"][i] = li + dlen
    co["rate"][i] = ld_new
    # On the chassis: the strut force along z_m, the rest across it.
    q0 = g0 + m_u * (0.0 - a0)
    q1 = g1 + m_u * (0.0 - a1)
    q2 = g2 + m_u * (-g - a2)
    qz = q0 * z0 + q1 * z1 + q2 * z2
    f = co["chassis_force"]
    f[i, 0] = fs_new * z0 + q0 - qz * z0
    f[i, 1] = fs_new * z1 + q1 - qz * z1
    f[i, 2] = fs_new * z2 + q2 - qz * z2
    p = co["point"]
    if fz > 0.0:
        for j in range(3):
            p[i, j] = point_w[i, j]
    else:  # in the air: at the wheel centre, on the strut line below the hardpoint
        p[i, 0] = p_hp_w[i, 0] - li * z0
        p[i, 1] = p_hp_w[i, 1] - li * z1
        p[i, 2] = p_hp_w[i, 2] - li * z2
