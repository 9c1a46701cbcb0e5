"""The engine's vibration through its mounts, in closed form (no extra bodies; compiled).

:func:`mount_wrench` advances the crank angle of the powertrain state
(:class:`~vehiclesim.physics.powertrain.PowertrainState`) over a physics step and adds the
step's mean mount force and torque to the chassis wrench, from the engine numbers of
:class:`~vehiclesim.physics.powertrain.PowertrainParams`.

The crank angle integrates ``omega_e``. An inline four's first-order forces and
couples and its odd torque orders cancel; what remains is at the even orders:

- the free vertical inertia force of the reciprocating masses ``m`` (per cylinder,
  crank radius ``r``, ``lambda = r / l``):
  ``F = 4 m r omega^2 (lambda cos 2theta - (lambda^3 / 4 + 15 lambda^5 / 128) cos
  4theta)``, along the cylinder axes (z_m);
- the torque about the crankshaft (y_m) the block reacts: the gas torque at orders
  2 and 4, ``4 A r (c_k0 + c_k1 IMEP)`` (A the piston area; tangential-pressure
  harmonics linear in the indicated mean effective pressure, IMEP from the
  indicated torque: brake torque plus friction and pumping), and the inertia torque
  ``-m r^2 omega^2 (2 sin 2theta + lambda^2 sin 4theta)``.

Each order reaches the chassis through the mounts as through a single-degree mount
mode with hysteretic (rubber) damping, the steady-state transmissibility ``H(f) =
(1 + i eta) / (1 - (f / f_n)^2 + i eta)`` at the order's frequency (vertical mode
for the force, roll mode for the torque), averaged over the physics step (the
impulse of the step is exact) and faded out between 30 % and 45 % of the physics
rate (orders the step cannot carry). The force acts at the engine's position.

Units SI (rad/s inside).
"""

from __future__ import annotations

import math

from compiled import jit

FADE_LO, FADE_HI = 0.30, 0.45  # fraction of the physics rate: vibration orders faded out


@jit
def _transmit(f_n, loss, f):  # type: ignore[no-untyped-def]
    """Mount transmissibility (re, im) at frequency f (Hz) for mode f_n (Hz), loss
    factor ``loss``: (1 + i eta) / (1 - (f / f_n)^2 + i eta)."""
    r2 = (f / f_n) ** 2
    den_re = 1.0 - r2
    d = den_re * den_re + loss * loss
    return (den_re + loss * loss) / d, (loss * den_re - loss) / d


@jit
def _order_mean(amp, phase, k, th0, dth, h_re, h_im, fade):  # type: ignore[no-untyped-def]
    """Mean over the step of Re{amp H e^{i (k theta + phase)}} with theta from th0 over
    dth (rad)."""
    a0 = k * th0 + phase
    if dth > 1e-9:
        kd = k * dth
        # mean of e^{i a} over [a0, a0 + kd]: (e^{i (a0 + kd)} - e^{i a0}) / (i kd)
        c = (math.sin(a0 + kd) - math.sin(a0)) / kd
        s = -(math.cos(a0 + kd) - math.cos(a0)) / kd
    else:
        c = math.cos(a0)
        s = math.sin(a0)
    return amp * fade * (h_re * c - h_im * s)


@jit
def mount_wrench(pt, s, dt, rate_hz, C, wrench):  # type: ignore[no-untyped-def]
    """Advance the crank angle over the step and add the mounts' vibration force and
    torque (the step's means) to ``wrench`` (6,) (N, N m about the CoM, w); C the
    chassis attitude C_m_w (3, 3)."""
    w = s.omega_e
    th0 = s.theta
    dth = w * dt
    s.theta = (th0 + dth) % (2.0 * math.pi)
    f_rot = w / (2.0 * math.pi)
    w2 = w * w
    force = 0.0
    torque = 0.0
    ar4 = 4.0 * pt.area_r
    for k in (2.0, 4.0):
        f = k * f_rot
        fade = (FADE_HI * rate_hz - f) / ((FADE_HI - FADE_LO) * rate_hz)
        if fade <= 0.0:
            continue
        fade = min(fade, 1.0)
        if k == 2.0:
            f_amp = 4.0 * pt.m_r * w2 * pt.lam
            gas = ar4 * (pt.gas2_0 + pt.gas2_1 * s.imep)
            ph_g = pt.phase2
            inert = 2.0 * pt.m_r2 * w2
        else:
            f_amp = -4.0 * pt.m_r * w2 * pt.a4
            gas = ar4 * (pt.gas4_0 + pt.gas4_1 * s.imep)
            ph_g = pt.phase4
            inert = pt.lam * pt.lam * pt.m_r2 * w2
        hv_re, hv_im = _transmit(pt.f_vert, pt.loss, f)
        hr_re, hr_im = _transmit(pt.f_roll, pt.loss, f)
        force += _order_mean(f_amp, 0.0, k, th0, dth, hv_re, hv_im, fade)
        # crank torque: gas sin(k theta + phase) - inertia sin(k theta), as cosines
        torque += _order_mean(gas, ph_g - 0.5 * math.pi, k, th0, dth, hr_re, hr_im, fade)
        torque -= _order_mean(inert, -0.5 * math.pi, k, th0, dth, hr_re, hr_im, fade)
    torque = -torque  # the block reacts the crank torque
    s.mount_force = force
    s.mount_torque = torque
    # In w: the force along z_m at the engine, the torque about y_m.
    fz = (C[0, 2] * force, C[1, 2] * force, C[2, 2] * force)
    lm = pt.lever_m
    r0 = C[0, 0] * lm[0] + C[0, 1] * lm[1] + C[0, 2] * lm[2]
    r1 = C[1, 0] * lm[0] + C[1, 1] * lm[1] + C[1, 2] * lm[2]
    r2 = C[2, 0] * lm[0] + C[2, 1] * lm[1] + C[2, 2] * lm[2]
    wrench[0] += fz[0]
    wrench[1] += fz[1]
    wrench[2] += fz[2]
    wrench[3] += r1 * fz[2] - r2 * fz[1] + C[0, 1] * torque
    wrench[4] += r2 * fz[0] - r0 * fz[2] + C[1, 1] * torque
    wrench[5] += r0 * fz[1] - r1 * fz[0] + C[2, 1] * torque
