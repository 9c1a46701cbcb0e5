"""The target speed of the driver: a piecewise-linear profile in time.

``scenario.speed_profile`` knots (s, m/s), constant before the first and after the last
knot; :func:`profile_distance` integrates it exactly, which places the scenarios'
patches and bumps where the car is at a given time. The kernels (:func:`profile_at`)
are compiled by :func:`compiled.jit`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from compiled import jit
from vehiclesim.scenario import SpeedPoint


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """Knots of a piecewise-linear speed profile: times ``t_s`` (s, strictly increasing)
    and speeds ``v_mps`` (m/s). Constant before the first and after the last knot.
    ``array`` (2, n): the same knots for the kernels (row 0 times, row 1 speeds)."""

    t_s: tuple[float, ...]
    v_mps: tuple[float, ...]
    array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        knots = np.array((self.t_s, self.v_mps), dtype=float)
        knots.flags.writeable = False  # it mirrors the fields it was built from
        object.__setattr__(self, "array", knots)

    @classmethod
    def from_points(cls, points: Sequence[SpeedPoint]) -> SpeedProfile:
        return cls(tuple(p.t_s for p in points), tuple(p.speed_mps for p in points))


@jit
def knot_index(t_k, t):  # type: ignore[no-untyped-def]
    """Index i of the piece [t_i, t_i+1] of the knot times t_k (n,) holding t; -1
    before, n-1 after the knots (``bisect_right(t_k, t) - 1``)."""
    lo, hi = 0, t_k.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if t < t_k[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo - 1


@jit
def profile_at(knots, t):  # type: ignore[no-untyped-def]
    """Target speed (m/s) and its slope (m/s^2) at time t (s) from the profile knots
    (2, n) (:attr:`SpeedProfile.array`). Outside the knots: the end speed, slope 0; at a
    knot the slope of the piece that starts there."""
    t_k, v_k = knots[0], knots[1]
    n = t_k.shape[0]
    i = knot_index(t_k, t)
    if i < 0:
        return v_k[0], 0.0
    if i >= n - 1:
        return v_k[n - 1], 0.0
    t0, t1 = t_k[i], t_k[i + 1]
    v0, v1 = v_k[i], v_k[i + 1]
    return v0 + (v1 - v0) * (t - t0) / (t1 - t0), (v1 - v0) / (t1 - t0)


def speed_target(profile: SpeedProfile, t: float | np.ndarray) -> float | np.ndarray:
    """Target speed (m/s) at time t (s); vectorised for an ndarray of times."""
    if isinstance(t, np.ndarray):
        return np.interp(t, profile.t_s, profile.v_mps)
    return profile_at(profile.array, float(t))[0]


def speed_target_accel(profile: SpeedProfile, t: float) -> float:
    """Slope of the target speed (m/s^2) at time t; 0 outside the knots. At a knot the
    slope of the piece that starts there."""
    return profile_at(profile.array, float(t))[1]


def profile_distance(profile: SpeedProfile, t: float | np.ndarray) -> float | np.ndarray:
    """Distance (m) driven by time t when the profile is followed exactly from t_s[0]
    (exact integral of the piecewise-linear speed): used to place patches and bumps."""
    tk = np.asarray(profile.t_s, dtype=float)
    vk = np.asarray(profile.v_mps, dtype=float)
    s_k = np.concatenate(([0.0], np.cumsum(0.5 * (vk[:-1] + vk[1:]) * np.diff(tk))))
    tt = np.asarray(t, dtype=float)
    tc = np.clip(tt, tk[0], tk[-1])
    i = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, max(len(tk) - 2, 0))
    if len(tk) == 1:
        s = vk[0] * (tt - tk[0])
    else:
        dt = tc - tk[i]
        slope = (vk[i + 1] - vk[i]) / (tk[i + 1] - tk[i])
        s = s_k[i] + vk[i] * dt + 0.5 * slope * dt * dt + vk[-1] * np.maximum(tt - tk[-1], 0.0)
    return float(s) if np.ndim(s) == 0 else s
