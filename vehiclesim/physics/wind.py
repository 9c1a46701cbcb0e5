"""Crosswind on the car: a mean wind plus Dryden turbulence of its lateral component.

The turbulence is a frozen field (Taylor) that the car crosses at its airspeed ``V_air``;
its lateral component, seen from the car, has the Dryden spectrum of MIL-F-8785C with
length scale L and standard deviation sigma,

    Phi(omega) ~ sigma^2 (1 + 3 (T omega)^2) / (1 + (T omega)^2)^2,   T = L / V_air

made by the shaping filter ``H(s) = sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2`` on
white noise of unit two-sided spectral density (its output variance is exactly sigma^2:
the integral of |H|^2 over all frequencies is 2 pi sigma^2). Stepped with the physics
(semi-implicit Euler; T is about a second, the step a few milliseconds).

Force: a car's side force in a crosswind is ``0.5 rho A C_y(beta) V_air^2`` with the
aerodynamic side-slip ``beta ~ w_lateral / V_air`` and ``C_y ~ C_y_beta beta`` (a saloon's
C_y_beta is 2-3 per radian on its frontal area), so ``F = 0.5 rho A C_y_beta V_air
w_lateral``, applied at the centre of mass along the car's right axis (no yaw moment:
the physics applies the driver's force at the centre of mass).
"""

from __future__ import annotations

import math

import numpy as np

from vehiclesim.scenario import Wind
from vehiclesim.truth.types import ChassisState

_SQRT3 = math.sqrt(3.0)
_MIN_AIRSPEED = 1.0  # m/s: below, the frozen-field time scale is held at L / 1 m/s


class CrosswindTurbulence:
    """``force_w(t, chassis)`` once per physics step with increasing t: the wind's side
    force on the chassis, world frame, N. ``lateral_wind`` is the last lateral wind
    component (m/s, + from the left, pushing right); with ``keep_history`` ``history``
    keeps (t, w, F) per step."""

    def __init__(
        self, cfg: Wind, rng: np.random.Generator, dt: float, keep_history: bool = False
    ) -> None:
        self.cfg = cfg
        self.keep_history = keep_history
        self._rng = rng
        self._dt = dt
        # the wind's velocity (where it blows to), ENU
        to = math.radians(cfg.from_deg + 180.0)
        self.mean_n = cfg.mean_speed_mps * np.array((math.sin(to), math.cos(to)))
        self.reset()

    def reset(self) -> None:
        self._x = 0.0  # shaping-filter state and its derivative
        self._xd = 0.0
        self._t: float | None = None
        self._noise = np.empty(0)
        self._i = 0
        self.lateral_wind = 0.0
        self.history: list[tuple[float, float, float]] = []

    def _normal(self) -> float:
        if self._i >= self._noise.size:
            self._noise = self._rng.standard_normal(4096)
            self._i = 0
        n = float(self._noise[self._i])
        self._i += 1
        return n

    def _turbulence(self, dt: float, v_air: float) -> float:
        """Advance the shaping filter by dt (s) at airspeed v_air: the gust, m/s."""
        sigma = self.cfg.turbulence_sigma_mps
        if sigma == 0.0:
            return 0.0
        T = self.cfg.turbulence_length_m / max(v_air, _MIN_AIRSPEED)
        u = self._normal() / math.sqrt(dt)  # unit two-sided spectral density
        # T^2 x'' + 2 T x' + x = u; y = sigma sqrt(T) (x + sqrt(3) T x')
        xdd = (u - 2.0 * T * self._xd - self._x) / (T * T)
        self._xd += dt * xdd
        self._x += dt * self._xd
        return sigma * math.sqrt(T) * (self._x + _SQRT3 * T * self._xd)

    def force_w(self, t: float, chassis: ChassisState) -> np.ndarray:
        """Side force (3,), N, world frame, at time t (advances the turbulence once per
        new t)."""
        C = chassis.C_m_w
        right = np.array((C[0, 0], C[1, 0]))
        fwd = np.array((C[0, 1], C[1, 1]))
        nr, nf = float(np.hypot(*right)), float(np.hypot(*fwd))
        if nr < 1e-6 or nf < 1e-6:
            return np.zeros(3)
        right, fwd = right / nr, fwd / nf
        air = self.mean_n - chassis.v_w[:2]  # air velocity relative to the car
        v_air = max(-float(air @ fwd), 0.0)  # head-on airspeed along the car
        if self._t is None or t > self._t:
            dt = self._dt if self._t is None else t - self._t
            gust = self._turbulence(dt, float(np.hypot(*air)))
            self.lateral_wind = float(air @ right) + gust
            self._t = t
        c = self.cfg
        f = 0.5 * c.air_density_kg_m3 * c.frontal_area_m2 * c.side_force_per_rad
        f *= max(v_air, _MIN_AIRSPEED) * self.lateral_wind
        if self.keep_history:
            self.history.append((t, self.lateral_wind, f))
        return np.array((f * right[0], f * right[1], 0.0))
