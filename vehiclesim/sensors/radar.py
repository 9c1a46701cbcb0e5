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

import numpy as np

from align.messages import SpeedSample
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.sensors.base import DecimatingSensor, GaussMarkovError
from vehiclesim.truth.builder import TruthRow


def forward_speed_at(row: TruthRow, r_m: tuple[float, float, float]) -> float:
    """y_m component of the ground velocity at the point r_m (m frame), m/s."""
    C = row.C_m_n
    v = row.v_n
    w = row.omega_wm_m
    # e_y . C_m_n^T v_n is the dot product of C's second column with v
    v_fwd = C[0, 1] * v[0] + C[1, 1] * v[1] + C[2, 1] * v[2]
    return float(v_fwd + w[2] * r_m[0] - w[0] * r_m[2])


class VirtualRadar(DecimatingSensor[SpeedSample]):
    """Feed every physics step's TruthRow; get a radar SpeedSample at its rate (from
    step 0 on). ``dK_series()`` returns the true scale-factor error at each sample."""

    name = "radar"

    def __init__(
        self,
        cfg: RadarConfig,
        physics_rate_hz: int,
        rng: np.random.Generator,
        ideal: bool = False,
    ) -> None:
        super().__init__(cfg.rate_hz, physics_rate_hz)
        self.r_m = tuple(float(x) for x in cfg.lever_arm_m)
        self.scale_factor = GaussMarkovError(
            0.0 if ideal else float(cfg.scale_factor_sigma), float(cfg.scale_factor_correlation_s)
        )
        self.noise_mps = 0.0 if ideal else float(cfg.noise_mps)
        self._rng = rng

    def sample(self, row: TruthRow) -> SpeedSample:
        v = forward_speed_at(row, self.r_m)
        if self.scale_factor.sigma == 0.0 and self.noise_mps == 0.0:
            dK, noise = self.scale_factor.hold(row.t, 0.0), 0.0
        else:
            n1, n2 = self._rng.standard_normal(2).tolist()
            dK = self.scale_factor.step(row.t, n1)
            noise = self.noise_mps * n2
        return SpeedSample(row.t, v * (1.0 + dK) + noise, "radar")

    @property
    def dK(self) -> float:
        """The true scale-factor error of the latest sample (0 before the first)."""
        return self.scale_factor.value

    def dK_series(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, dK)`` arrays, one entry per emitted sample."""
        return self.scale_factor.series()
