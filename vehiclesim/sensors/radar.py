"""Virtual Doppler ground-speed radar.

Measures the speed over ground along the vehicle's forward axis y_m at its mounting
point ``r`` (``sensors.radar.lever_arm_m``, m frame from the rear axle centre), from the
chassis motion, never from the wheels, so it is blind to wheel slip:

    V_true = e_y . (C_m_n^T v_n + omega_wm_m x r)
    V_meas = V_true (1 + dK(t)) + sigma_v n

``dK`` is a first-order Gauss-Markov process (steady-state sigma, correlation time tau),
discretised exactly: ``dK_k = exp(-dt/tau) dK_{k-1} + sigma sqrt(1 - exp(-2 dt/tau)) n``,
started from its stationary distribution.
"""

from __future__ import annotations

import math

import numpy as np

from align.messages import SpeedSample
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.truth.builder import TruthRow


def gauss_markov_step(x: float, dt: float, sigma: float, tau: float, n: float) -> float:
    """Exact discrete step of dx/dt = -x/tau + w with stationary std ``sigma``;
    ``n`` is a standard normal draw."""
    phi = math.exp(-dt / tau)
    return phi * x + sigma * math.sqrt(max(0.0, 1.0 - phi * phi)) * n


def forward_speed_at(row: TruthRow, r_m: tuple[float, float, float]) -> float:
    """y_m component of the ground velocity at the point r_m (m frame), m/s."""
    C = row.C_m_n
    v = row.v_n
    w = row.omega_wm_m
    # e_y . C_m_n^T v_n is the dot product of C's second column with v
    v_fwd = C[0, 1] * v[0] + C[1, 1] * v[1] + C[2, 1] * v[2]
    return float(v_fwd + w[2] * r_m[0] - w[0] * r_m[2])


class VirtualRadar:
    """Feed every physics step's TruthRow; get a radar SpeedSample at its rate (from
    step 0 on). ``dK_series()`` returns the true scale-factor error at each sample."""

    def __init__(
        self, cfg: RadarConfig, physics_rate_hz: int, rng: np.random.Generator,
        ideal: bool = False,
    ) -> None:
        if physics_rate_hz % cfg.rate_hz:
            raise ValueError("radar rate must divide the physics rate")
        self.decimation = physics_rate_hz // cfg.rate_hz
        self.r_m = tuple(float(x) for x in cfg.lever_arm_m)
        self.sigma_dK = 0.0 if ideal else float(cfg.scale_factor_sigma)
        self.tau_dK = float(cfg.scale_factor_correlation_s)
        self.noise_mps = 0.0 if ideal else float(cfg.noise_mps)
        self._rng = rng
        self._k = 0
        self._dK = 0.0
        self._t_last: float | None = None
        self._t: list[float] = []
        self._dKs: list[float] = []

    def step(self, row: TruthRow) -> SpeedSample | None:
        k = self._k
        self._k += 1
        if k % self.decimation:
            return None
        v = forward_speed_at(row, self.r_m)
        if self.sigma_dK == 0.0 and self.noise_mps == 0.0:
            dK, noise = 0.0, 0.0
        else:
            n1, n2 = self._rng.standard_normal(2).tolist()
            if self._t_last is None:
                dK = self.sigma_dK * n1
            else:
                dK = gauss_markov_step(self._dK, row.t - self._t_last, self.sigma_dK,
                                       self.tau_dK, n1)
            noise = self.noise_mps * n2
        self._dK = dK
        self._t_last = row.t
        self._t.append(row.t)
        self._dKs.append(dK)
        return SpeedSample(row.t, v * (1.0 + dK) + noise, "radar")

    @property
    def dK(self) -> float:
        """The true scale-factor error of the latest sample (0 before the first)."""
        return self._dK

    def dK_series(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, dK)`` arrays, one entry per emitted sample."""
        return np.array(self._t), np.array(self._dKs)
