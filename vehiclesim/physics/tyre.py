"""The tyre.

Pacejka's magic formula ``y = D sin(C atan(B s - E (B s - atan(B s))))``, chosen over a
brush model because its four numbers map directly onto the quantities that matter here
(slip stiffness, peak, peak slip, sliding friction) and it is cheap. Load dependence:
``D = mu Fz (1 + p_D (Fz - Fz0) / Fz0)`` (load sensitivity: a heavier tyre has a lower
friction coefficient), longitudinal slip stiffness ``C_kappa = p_Kx Fz``, cornering
stiffness ``C_alpha = p_Ky1 Fz0 sin(2 atan(Fz / (p_Ky2 Fz0)))`` (saturates with load),
both independent of mu, so ``B = C_slip / (C D)``: on ice the curve keeps its slope and
peaks at a small slip. Combined slip by similarity: with normalised slips ``x = kappa /
kappa_pk``, ``y = tan(alpha) / alpha_pk``, ``rho = sqrt(x^2 + y^2)``, ``F_x = (x / rho)
F_x0(rho kappa_pk)`` and ``F_y = -(y / rho) F_y0(rho alpha_pk)``: a wheel that uses its
grip for braking has little left for cornering (a locked wheel does not steer).

``VehicleParams.wheel_table[wheel]["tyre"]`` holds a wheel's numbers (``TYRE_DTYPE`` of
:mod:`vehiclesim.physics.vehicle`); :func:`_tyre` is the compiled kernel the wheel step
calls, :func:`vehiclesim.physics.vehicle.tyre_forces` and ``peak_slip_angle`` its
steady-state readings for a car's wheel.
"""

from __future__ import annotations

import math

from compiled import jit


@jit
def _tyre(k, fz, mu, kappa, ta):  # type: ignore[no-untyped-def]
    """Combined-slip magic formula (see the module docstring) for load ``fz`` > 0 N.

    Returns (F_x forward, F_y left, dF_x/dkappa clipped >= 0, D_x, D_y, kappa_pk,
    alpha_pk). ``k`` is ``VehicleParams.wheel_table[wheel]["tyre"]`` (TYRE_DTYPE: the
    numbers of ``VehicleParams._d[6][wheel]``). One function for speed: it runs four
    times per step."""
    fz0, pdx, pdy, pkx, ky1, ky2 = k["fz0"], k["pdx"], k["pdy"], k["pkx"], k["ky1"], k["ky2"]
    cx, cy, ex, ey, tx, ty = k["cx"], k["cy"], k["ex"], k["ey"], k["tx"], k["ty"]
    mu = mu if mu > 1e-3 else 1e-3  # noqa: FURB136
    dfz = (fz - fz0) / fz0
    dx = mu * fz * (1.0 + pdx * dfz)
    dy = mu * fz * (1.0 + pdy * dfz)
    bx = pkx * fz / (cx * dx)  # B = slip stiffness / (C D)
    by = ky1 * math.sin(2.0 * math.atan(fz / ky2)) / (cy * dy)
    # Peak slips of the pure curves with E = 0 (only a scale for the combined slip).
    kpk = tx / bx
    apk = ty / by
    x = kappa / kpk
    y = ta / apk
    r2 = x * x + y * y
    if r2 < 1e-18:
        c_kappa = cx * bx * dx
        return c_kappa * kappa, -cy * by * dy * ta, c_kappa, dx, dy, kpk, apk
    rho = math.sqrt(r2)
    # Longitudinal curve at the equivalent slip s = rho kpk, so B s = rho tx; and slope.
    bs = rho * tx
    if ex != 0.0:
        psi = bs - ex * (bs - math.atan(bs))
        dpsi = bx * (1.0 - ex * (1.0 - 1.0 / (1.0 + bs * bs)))
    else:
        psi, dpsi = bs, bx
    phi = cx * math.atan(psi)
    fx0 = dx * math.sin(phi)
    dfx0 = dx * math.cos(phi) * cx / (1.0 + psi * psi) * dpsi
    bs = rho * ty
    if ey != 0.0:
        bs -= ey * (bs - math.atan(bs))
    fy0 = dy * math.sin(cy * math.atan(bs))
    # d/dkappa of (x/rho) fx0(rho kpk): secant part (lateral share) + tangent part.
    kk = (y * y / r2) * fx0 / (rho * kpk) + (x * x / r2) * dfx0
    kk = kk if kk > 0.0 else 0.0  # noqa: FURB136
    return (x / rho * fx0, -y / rho * fy0, kk, dx, dy, kpk, apk)
