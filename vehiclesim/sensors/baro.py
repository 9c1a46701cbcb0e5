"""Virtual barometric altimeter: height of the IMU point + slowly drifting bias + noise.

    h_meas = h_imu + b(t) + sigma_h n,   b: first-order Gauss-Markov (sigma, tau),

exactly discretised and started from its stationary distribution.
"""

from __future__ import annotations

import numpy as np

from align.messages import BaroSample
from vehiclesim.scenario import Baro as BaroConfig
from vehiclesim.sensors.radar import gauss_markov_step
from vehiclesim.truth.builder import TruthRow


class VirtualBaro:
    """Feed every physics step's TruthRow; get a BaroSample at its rate.
    ``bias_series()`` returns the true bias at each sample."""

    def __init__(
        self, cfg: BaroConfig, physics_rate_hz: int, rng: np.random.Generator,
        ideal: bool = False,
    ) -> None:
        if physics_rate_hz % cfg.rate_hz:
            raise ValueError("baro rate must divide the physics rate")
        self.decimation = physics_rate_hz // cfg.rate_hz
        self.bias_sigma_m = 0.0 if ideal else float(cfg.bias_sigma_m)
        self.bias_tau_s = float(cfg.bias_correlation_s)
        self.noise_m = 0.0 if ideal else float(cfg.noise_m)
        self._rng = rng
        self._k = 0
        self._b = 0.0
        self._t_last: float | None = None
        self._t: list[float] = []
        self._bs: list[float] = []

    def step(self, row: TruthRow) -> BaroSample | None:
        k = self._k
        self._k += 1
        if k % self.decimation:
            return None
        if self.bias_sigma_m == 0.0 and self.noise_m == 0.0:
            b, noise = 0.0, 0.0
        else:
            n1, n2 = self._rng.standard_normal(2).tolist()
            if self._t_last is None:
                b = self.bias_sigma_m * n1
            else:
                b = gauss_markov_step(self._b, row.t - self._t_last, self.bias_sigma_m,
                                      self.bias_tau_s, n1)
            noise = self.noise_m * n2
        self._b = b
        self._t_last = row.t
        self._t.append(row.t)
        self._bs.append(b)
        return BaroSample(row.t, row.imu_h + b + noise)

    def bias_series(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._t), np.array(self._bs)
