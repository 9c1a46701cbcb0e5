"""The car's wheels as compiled kernels: one pass over the four wheels per physics step.

:func:`wheel_step` is the body of :func:`vehiclesim.physics.vehicle.wheel_forces` (the
pure-Python entry with its types and parameters, :class:`~vehiclesim.physics.vehicle.
VehicleParams`); the suspended-wheel car (:mod:`vehiclesim.physics.unsprung`) reuses its
pieces: :func:`strut_lengths`, :func:`strut_load`, :func:`tyre_contact` and
:func:`_friction_step`; the car step (:mod:`vehiclesim.physics.car_step`) the drive torque
and the drag. Records are read by field name (``WHEEL_DTYPE``, ``CAR_DTYPE`` of
:mod:`vehiclesim.physics.vehicle`), so this module needs no types of its own.

Force model
-----------
Suspension: along ``z_m``: ``F_s = k x + c dx/dt + F_arb + F_bump`` with compression
``x = free_length - (distance - r)``; the rate is ``dx/dt = -(v_hp . n) / (z_m . n)``
(exact for a locally flat road, needs no previous distance, so the first contact has no
spike); anti-roll bars per axle ``F_arb = +-k_arb (x_left - x_right)``; a bump stop, a
progressive spring ``k_bs d (1 + (d / d_p)^2)`` past ``bump_travel`` above static,
stops the chassis reaching the ground on landings. ``F_s >= 0`` (the road cannot
pull). The wheel is out of contact when the ray misses or the distance exceeds full
droop. The ground reaction is then ``N n + F_x e_f + F_y e_l`` with the normal load
``N = F_s / (z_m . n)`` (the component of the ground force along the strut equals the
spring force), ``e_f`` the wheel heading (after steer) projected onto the contact
plane and ``e_l = n x e_f`` (to the left). Applying the strut force along ``z_m``
instead would add a sideways push ``F_s sin(roll)`` that no tyre produces.

Tyre: Pacejka's magic formula with combined slip by similarity
(:mod:`vehiclesim.physics.tyre`).

Low speed: first-order relaxation of the slips (lengths ``sigma_x``, ``sigma_y``),
``sigma dkappa'/dt + |v_x| kappa' = omega r - v_x`` and
``sigma dtan(alpha')/dt + |v_x| tan(alpha') = v_l``, so at standstill the tyre is a
spring (stiffness ``C / sigma``) instead of a singular slip; below ``v_low`` a damper
``c_low Fz (slip velocity)`` fades in, so the tyre spring does not ring; the total
force stays within the friction ellipse. A car held by its brakes on a 10 % slope
stands still; the relaxed slips are clipped near the peak slip at low speed, so a
reversing slide does not first unwind a wound-up state.

Wheel spin: ``I_w domega/dt = T_drive - r F_x - T_fric sign(omega)`` with
``T_fric = T_brake + f_rr Fz r`` (brake and rolling resistance, both friction). The
slip stiffness makes this stiff (time constants down to ~0.5 ms), so ``omega`` and
``kappa'`` are updated together by a linearised implicit (backward Euler) step, exact
for the linear part; friction is handled as Coulomb friction: it stops the wheel
within a step but never reverses it, and a wheel stays locked at ``omega = 0`` while
the brake torque exceeds the torque that would turn it. Drive: rear wheels, open
differential (equal torque), ``T = throttle min(T_max, P_max / (2 |omega_mean|))``,
faded out near ``omega_max`` (rev limiter), so a wheel on ice spins up but not forever.

Diagnostics (``WheelState``, the truth record's ``slip_ratio_*``, ``slip_angle_*``):
``slip_ratio = (omega r - v_x) / max(|v_x|, v_eps)`` and
``slip_angle = atan2(v_l, max(|v_x|, v_eps))``, kinematic (not relaxed), with ``v_x``,
``v_l`` the contact point's velocity along the wheel heading and to its left, so the
slip angle is + when the contact patch slides to the left; a wheel out of contact
reports 0 for both and ``load = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit
from vehiclesim.physics.tyre import _tyre


@jit
def _ackermann(max_steer, L, half, steer):  # type: ignore[no-untyped-def]
    """:func:`~vehiclesim.physics.vehicle.ackermann_angles` from the wheelbase L and half
    the front track (m)."""
    s = min(max(steer, -max_steer), max_steer)
    t = math.tan(s)
    # tan(delta_l) = L / (R - half) with R = L / tan(s) the turn radius (+ left).
    return math.atan(L * t / (L - half * t)), math.atan(L * t / (L + half * t))


@jit
def _drive_torque(max_torque, max_power, omega_max, throttle, w_mean):  # type: ignore[no-untyped-def]
    """Drive torque (N m) per rear wheel at mean driven wheel speed ``w_mean`` (rad/s)."""
    aw = abs(w_mean)
    t = max_torque
    if aw * t * 2.0 > max_power:
        t = max_power / (2.0 * aw)
    # Linear fade over the last 5 % of the rev range: a hard cut would chatter.
    fade = (omega_max - aw) / (0.05 * omega_max)
    if fade < 1.0:
        t *= max(fade, 0.0)
    return throttle * t


@jit
def drag_force_w(air_density, drag_area, vx, vy, vz):  # type: ignore[no-untyped-def]
    """Aerodynamic drag ``(Fx, Fy, Fz)`` N, w, for the air-relative velocity (m/s, w)."""
    c = -0.5 * air_density * drag_area * math.sqrt(vx * vx + vy * vy + vz * vz)
    return c * vx, c * vy, c * vz


@jit
def _friction_step(denom, p_mom, t_fric_dt):  # type: ignore[no-untyped-def]
    """Implicit Coulomb friction on a wheel: the new omega (rad/s) from the friction-free
    angular momentum ``p_mom = I omega_o + dt * torques`` (kg m^2/s), the friction impulse
    bound ``t_fric_dt`` (N m s) and ``denom = I + dt r dF/domega`` (kg m^2). Friction
    stops the wheel within the step but never reverses it."""
    if p_mom > t_fric_dt:
        return (p_mom - t_fric_dt) / denom
    if p_mom < -t_fric_dt:
        return (p_mom + t_fric_dt) / denom
    return 0.0


@jit
def strut_lengths(car, hit, dist):  # type: ignore[no-untyped-def]
    """Massless wheels: spring lengths (4,) m (hit distance minus the radius, full droop
    when out of reach), in-contact flags (4,) and the anti-roll bar forces of the front
    and rear axle (N, + on the left wheel): the bars couple left and right."""
    r = car["wheel_radius"]
    len_max = car["len_max"]
    length = np.full(4, len_max)
    touch = np.zeros(4, np.bool_)
    for i in range(4):
        if hit[i]:
            li = dist[i] - r
            if li <= len_max:
                length[i] = li
                touch[i] = True
    arb_f = car["anti_roll_front"] * (length[1] - length[0])  # = k (x_l - x_r)
    arb_r = car["anti_roll_rear"] * (length[3] - length[2])
    return length, touch, arb_f, arb_r


@jit
def strut_load(wt, car, li, arb, n0, n1, n2, z0, z1, z2, v0, v1, v2):  # type: ignore[no-untyped-def]
    """Normal load (N, 0 when the strut would pull) of a massless wheel in contact: spring,
    damper, anti-roll bar ``arb`` and bump stop at spring length ``li`` (m), with the
    compression rate of a locally flat road, ``-(v_hp . n) / (z_m . n)``; (n.) the road
    normal, (z.) z_m, (v.) the hardpoint velocity, all w."""
    zn = z0 * n0 + z1 * n1 + z2 * n2
    zn = zn if zn > 0.1 else 0.1  # noqa: FURB136 (the car on its side)
    rate = -(v0 * n0 + v1 * n1 + v2 * n2) / zn
    fs = wt["spring"] * (wt["free_length"] - li) + wt["damper"] * rate + arb
    len_bump = car["len_bump"]
    if li < len_bump:
        db = len_bump - li
        q = db / car["bump_stop_progression"]
        fs += car["bump_stop_rate"] * db * (1.0 + q * q)
    return fs / zn if fs > 0.0 else 0.0


@jit
def tyre_contact(  # noqa: C901 (the tyre of one wheel on the ground, one pass: axes,
    # contact velocity, relaxation, the implicit spin step, the friction ellipse)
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
    use_rate,
    wx,
    wy,
    wz,
    dist_i,
    omega_i,
    kappa_i,
    tan_alpha_i,
    mu_i,
    t_d,
    t_b,
    dt,
    inertia,
):  # type: ignore[no-untyped-def]
    """One wheel on the ground for one step: tyre forces and the implicit spin update.

    wt one WHEEL_DTYPE record, car the CAR_DTYPE record; fz N the normal load (> 0);
    (n0, n1, n2) the unit road normal, w; (v0, v1, v2) m/s the hardpoint velocity, w;
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) the axes x_m, y_m, z_m in w (the columns
    of C_m_w); sd, cd sine and cosine of the
    road-wheel angle; use_rate with (wx, wy, wz) rad/s the chassis rate, w; dist_i m the
    ray distance (hardpoint to contact); omega_i rad/s, kappa_i, tan_alpha_i the wheel
    state; mu_i the road friction; t_d N m drive, t_b N m brake torque; dt s; inertia
    kg m^2 the spin inertia about the axle (the wheel's, plus what the driveline adds).

    Returns ``(F0, F1, F2, omega, slip_ratio, slip_angle, kappa, tan_alpha)``: the ground
    reaction (N, w: fz n + F_x e_f + F_y e_l) and the new wheel state with the
    diagnostics of WheelState.
    """
    r = car["wheel_radius"]
    sig_x, sig_y = car["sigma_x"], car["sigma_y"]
    v_low, v_clip, v_eps = car["v_low"], car["v_clip"], car["v_eps"]
    c_low0 = car["low_speed_damping"]
    f_rr_r = car["f_rr_r"]
    # Tyre axes: heading after steer projected onto the contact plane; left = n x f.
    h0 = cd * y0 - sd * x0
    h1 = cd * y1 - sd * x1
    h2 = cd * y2 - sd * x2
    hn = h0 * n0 + h1 * n1 + h2 * n2
    f0, f1, f2 = h0 - hn * n0, h1 - hn * n1, h2 - hn * n2
    fn = 1.0 / math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    f0, f1, f2 = f0 * fn, f1 * fn, f2 * fn
    l0 = n1 * f2 - n2 * f1
    l1 = n2 * f0 - n0 * f2
    l2 = n0 * f1 - n1 * f0
    if use_rate:
        # Chassis point at the contact: lever -distance * z_m from the hardpoint.
        dd = -dist_i
        a0, a1, a2 = dd * z0, dd * z1, dd * z2
        v0 += wy * a2 - wz * a1
        v1 += wz * a0 - wx * a2
        v2 += wx * a1 - wy * a0
    vx = v0 * f0 + v1 * f1 + v2 * f2
    vl = v0 * l0 + v1 * l1 + v2 * l2
    avx = vx if vx > 0.0 else -vx
    vc = avx if avx > v_clip else v_clip  # noqa: FURB136

    # Lateral relaxation, backward Euler (unconditionally stable, exact steady
    # state); clipped to the peak slip at low speed (the tyre slides, no wind-up).
    ta = (sig_y * tan_alpha_i + dt * vl) / (sig_y + dt * avx)
    # Longitudinal: kappa_n = a + b omega_n (relaxation, backward Euler) and
    # I (omega_n - omega_o) = dt (T_d - r F) - friction, with F linearised about
    # kappa_o: F = F0 + K (kappa_n - kappa_o) + c_low (r omega_n - vx).
    ko = kappa_i
    fx_o, fy, kx, dx, dy, kpk, apk = _tyre(wt["tyre"], fz, mu_i, ko, ta)
    lim = (vl if vl > 0.0 else -vl) / vc
    lim = lim if lim > apk else apk  # noqa: FURB136
    if ta > lim or ta < -lim:
        ta = lim if ta > 0.0 else -lim

    # Low-speed damper, faded out by v_low (cosine blend: no kink in the force) and
    # by the slip (normalised rho = 1 at the peak): it damps the tyre spring while
    # the tyre grips and leaves a sliding tyre to its sliding friction.
    c_low = 0.0
    if avx < v_low:
        xo, yo = ko / kpk, ta / apk
        adh = 1.0 - math.sqrt(xo * xo + yo * yo)
        if adh > 0.0:
            c_low = c_low0 * fz * adh * 0.5 * (1.0 + math.cos(math.pi * avx / v_low))

    den = sig_x + dt * avx
    a = (sig_x * ko - dt * vx) / den
    b = dt * r / den
    g = fx_o + kx * (a - ko) - c_low * vx
    hh = kx * b + c_low * r
    t_fric_dt = dt * (t_b + f_rr_r * fz)
    w = _friction_step(inertia + dt * r * hh, inertia * omega_i + dt * (t_d - r * g), t_fric_dt)
    ka = a + b * w
    fx = g + hh * w  # the force the wheel saw: F0 + K (kappa_n - kappa_o) + damper
    lim = abs(w * r - vx) / vc
    lim = lim if lim > kpk else kpk  # noqa: FURB136
    if ka > lim or ka < -lim:
        ka = lim if ka > 0.0 else -lim

    fy -= c_low * vl
    # Friction ellipse: neither the dampers nor the linearisation may add grip the
    # road does not have. Saturated, the force no longer depends on omega: redo the
    # wheel with it (Coulomb friction, stable).
    ex, ey = fx / dx, fy / dy
    e2 = ex * ex + ey * ey
    if e2 > 1.0:
        sc = 1.0 / math.sqrt(e2)
        fx *= sc
        fy *= sc
        w = _friction_step(inertia, inertia * omega_i + dt * (t_d - r * fx), t_fric_dt)
        ka = a + b * w
        if ka > lim or ka < -lim:
            ka = lim if ka > 0.0 else -lim

    vden = avx if avx > v_eps else v_eps  # noqa: FURB136
    return (
        fz * n0 + fx * f0 + fy * l0,
        fz * n1 + fx * f1 + fy * l1,
        fz * n2 + fx * f2 + fy * l2,
        w,
        (w * r - vx) / vden,
        math.atan2(vl, vden),
        ka,
        ta,
    )


@jit
def wheel_step(  # noqa: C901 (one compiled pass over the four wheels: contact, suspension,
    # spin and tyre per wheel in sequence; split, each piece would re-read the same records)
    wheel_tab,
    car_tab,
    C_m_w,
    v_hp_w,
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
    use_rate,
    wx,
    wy,
    wz,
    o,
):  # type: ignore[no-untyped-def]
    """The compiled body of :func:`~vehiclesim.physics.vehicle.wheel_forces` (the same
    arguments as arrays and floats).

    wheel_tab (4,) WHEEL_DTYPE, car_tab 0-d CAR_DTYPE: ``VehicleParams.wheel_table``,
    ``.car_table``;
    C_m_w (3, 3); v_hp_w (4, 3) m/s; hit (4,) bool, dist (4,) m, normal_w (4, 3), mu (4,)
    the contacts; omega, kappa, tan_alpha (4,) the wheel states at the start of the step;
    throttle, brake, steer the commands; dt s; use_rate with (wx, wy, wz) rad/s the
    chassis rate in w. Fills the WHEEL_OUT_DTYPE record ``o`` (``out[()]`` of a 0-d
    array).
    """
    car = car_tab[()]
    inertia = car["wheel_inertia"]
    x0, y0, z0 = C_m_w[0, 0], C_m_w[0, 1], C_m_w[0, 2]
    x1, y1, z1 = C_m_w[1, 0], C_m_w[1, 1], C_m_w[1, 2]
    x2, y2, z2 = C_m_w[2, 0], C_m_w[2, 1], C_m_w[2, 2]

    dl, dr = _ackermann(car["max_steer"], car["wheelbase"], car["half_track_front"], steer)
    t_drive = _drive_torque(
        car["max_drive_torque"],
        car["max_power"],
        car["omega_max"],
        throttle,
        0.5 * (omega[2] + omega[3]),
    )
    brake = 0.0 if brake < 0.0 else (1.0 if brake > 1.0 else brake)  # noqa: FURB136

    length, touch, arb_f, arb_r = strut_lengths(car, hit, dist)

    o_omega, o_load, o_sr, o_sa = o["omega"], o["load"], o["slip_ratio"], o["slip_angle"]
    o_kappa, o_ta, o_steer = o["kappa"], o["tan_alpha"], o["steer"]
    o_force, o_contact = o["force"], o["in_contact"]
    for i in range(4):
        o_omega[i] = o_load[i] = o_sr[i] = o_sa[i] = o_kappa[i] = o_ta[i] = 0.0
        o_steer[i] = o_contact[i] = o_force[i, 0] = o_force[i, 1] = o_force[i, 2] = 0.0
    o_steer[0], o_steer[1] = dl, dr
    for i in range(4):
        front = i < 2
        sd = math.sin(dl if i == 0 else dr) if front else 0.0
        cd = math.cos(dl if i == 0 else dr) if front else 1.0
        t_d = 0.0 if front else t_drive
        wt = wheel_tab[i]
        t_b = brake * wt["brake_torque"]
        arb = (arb_f if i == 0 else -arb_f) if front else (arb_r if i == 2 else -arb_r)
        fz = 0.0
        n0 = n1 = n2 = v0 = v1 = v2 = 0.0
        if touch[i]:
            n0, n1, n2 = normal_w[i, 0], normal_w[i, 1], normal_w[i, 2]
            v0, v1, v2 = v_hp_w[i, 0], v_hp_w[i, 1], v_hp_w[i, 2]
            fz = strut_load(wt, car, length[i], arb, n0, n1, n2, z0, z1, z2, v0, v1, v2)
        if fz <= 0.0:
            # Out of contact (or unloaded): the wheel spins under its torques only.
            o_omega[i] = _friction_step(inertia, inertia * omega[i] + dt * t_d, dt * t_b)
            continue

        f0, f1, f2, w, sr, sa, ka, ta = tyre_contact(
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
            use_rate,
            wx,
            wy,
            wz,
            dist[i],
            omega[i],
            kappa[i],
            tan_alpha[i],
            mu[i],
            t_d,
            t_b,
            dt,
            inertia,
        )
        o_force[i, 0], o_force[i, 1], o_force[i, 2] = f0, f1, f2
        o_omega[i] = w
        o_load[i] = fz
        o_sr[i] = sr
        o_sa[i] = sa
        o_kappa[i] = ka
        o_ta[i] = ta
        o_contact[i] = 1.0
