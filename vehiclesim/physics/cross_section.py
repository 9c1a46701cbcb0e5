"""The road's cross-section: cross slope (camber), crown and ruts, as heights over the
route coordinates ``(s, l)`` (route distance, lateral offset + left of travel, m).

Each is a road geometry that pushes a car off its axis: a tyre on a surface tilted across
the direction of travel carries a lateral force, so the driver steers against it and the
rear axle runs with a small side slip the non-holonomic constraint does not expect.

cross slope  ``c l``: the road rises to the left at ``c`` (a banked or cambered road),
             linear out to |l| = 6 m and eased to level over the next 8 m.
crown        ``-k A(l - l0)``: the road falls at ``k`` to both sides of its crown line
             ``l0`` (a two-lane road drained to both edges; the car drives in the right
             lane, so ``l0`` is about half a lane to its left). The crest is rounded over
             0.5 m; beyond 6 m from the crown line the fall eases to level like the slope.
ruts         two cosine troughs, ``depth (1 + cos(2 pi (l - c) / width)) / 2`` deep for
             |l - c| < width / 2 at ``c = +-spacing / 2``, over a route section
             ``[s_start, s_end]`` entered and left over 10 m ramps. Worn by trucks, their
             spacing (1.8-2.0 m) is wider than a car's track (1.55 m), so a car rides with
             its wheels on the trough walls.

The functions are the compiled scalar model the per-step ray cast calls and a loop over
many points for the numpy path (grids, meshes, the general ray cast); both return the
height and its derivatives ``dz/ds`` and ``dz/dl``.
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit

CROSS_LINEAR_M = 6.0  # m: cross slope and crown are exact out to this lateral offset
CROSS_EASE_M = 8.0  # m: and ease to level over this width
CROWN_ROUND_M = 0.5  # m: the crown's crest is a parabola over +- this
RUT_RAMP_M = 10.0  # m: a rut section's depth grows over this length at each end
MAX_RUTS = 16  # rut sections a scenario may have (the kernel's fixed table)
RUT_COLUMNS = 5  # s_start, s_end, depth, width, spacing


@jit
def eased_abs(a: float, rounding: float) -> tuple[float, float]:
    """``(A, dA/da)`` for ``a >= 0``: ``a`` out to CROSS_LINEAR_M, eased to a constant over
    CROSS_EASE_M beyond, and (``rounding`` > 0) a parabola ``a^2 / 2r + r / 2`` below
    ``rounding``, so ``A(|u|)`` is C1 in ``u``."""
    if a < rounding:
        return a * a / (2.0 * rounding) + 0.5 * rounding, a / rounding
    if a <= CROSS_LINEAR_M:
        return a, 1.0
    e = min(a - CROSS_LINEAR_M, CROSS_EASE_M)
    return CROSS_LINEAR_M + e - e * e / (2.0 * CROSS_EASE_M), 1.0 - e / CROSS_EASE_M


@jit
def _ramp(x: float, lo: float, hi: float) -> tuple[float, float]:
    """C1 weight 0 at ``x <= lo`` rising to 1 at ``x >= hi``, and d/dx."""
    t = min(max((x - lo) / (hi - lo), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t) / (hi - lo)


@jit
def cross_section(
    cross: float,
    crown: float,
    crown_l0: float,
    n_ruts: int,
    ruts: np.ndarray,
    s: float,
    lat: float,
) -> tuple[float, float, float]:
    """``(z, dz/ds, dz/dl)`` of the cross-section at (s, l): ``cross`` and ``crown`` as
    fractions (percent / 100), ``crown_l0`` m, ``ruts`` (>= n_ruts, 5) rows (s_start,
    s_end, depth, width, spacing) m."""
    z = 0.0
    dz_ds = 0.0
    dz_dl = 0.0
    if cross != 0.0:
        a = -lat if lat < 0.0 else lat
        sign = -1.0 if lat < 0.0 else (1.0 if lat > 0.0 else 0.0)
        A, dA = eased_abs(a, 0.0)
        z += cross * sign * A
        dz_dl += cross * dA
    if crown != 0.0:
        u = lat - crown_l0
        A, dA = eased_abs(-u if u < 0.0 else u, CROWN_ROUND_M)
        z -= crown * A
        dz_dl -= crown * dA * (-1.0 if u < 0.0 else 1.0)
    for j in range(n_ruts):
        s0, s1, depth, width, spacing = ruts[j, 0], ruts[j, 1], ruts[j, 2], ruts[j, 3], ruts[j, 4]
        if s <= s0 or s >= s1:
            continue
        ramp = min(RUT_RAMP_M, 0.5 * (s1 - s0))
        w_in, dw_in = _ramp(s, s0, s0 + ramp)
        w_out, dw_out = _ramp(s, s1 - ramp, s1)
        w, dw = w_in * (1.0 - w_out), dw_in * (1.0 - w_out) - w_in * dw_out
        for side in (-0.5, 0.5):
            u = lat - side * spacing
            if 2.0 * abs(u) < width:
                phase = 2.0 * math.pi * u / width
                trough = -0.5 * depth * (1.0 + math.cos(phase))
                z += w * trough
                dz_ds += dw * trough
                dz_dl += w * 0.5 * depth * math.sin(phase) * 2.0 * math.pi / width
    return z, dz_ds, dz_dl


@jit
def cross_section_many(
    cross: float,
    crown: float,
    crown_l0: float,
    n_ruts: int,
    ruts: np.ndarray,
    s: np.ndarray,
    lat: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`cross_section` at k points: ``(z, dz/ds, dz/dl)``, each (k,)."""
    k = s.shape[0]
    z, zs, zl = np.empty(k), np.empty(k), np.empty(k)
    for i in range(k):
        z[i], zs[i], zl[i] = cross_section(cross, crown, crown_l0, n_ruts, ruts, s[i], lat[i])
    return z, zs, zl
