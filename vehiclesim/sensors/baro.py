"""Virtual barometric altimeter: height of the IMU point + slowly drifting bias + noise.

    h_meas = h_imu + b(t) + sigma_h n,   b: first-order Gauss-Markov (sigma, tau),

exactly discretised and started from its stationary distribution.
"""

from __future__ import annotations

import numpy as np

from align.messages import BaroSample
from vehiclesim.scenario import Baro as BaroConfig
from vehiclesim.sensors.base import DecimatingSensor, GaussMarkovError
from vehiclesim.truth.truth_row import TruthRow


class VirtualBaro(DecimatingSensor[BaroSample]):
    """Feed every physics step's TruthRow; get a BaroSample at its rate.
    ``bias_series()`` returns the true bias at each sample."""

    name = "baro"

    def __init__(
        self,
        cfg: BaroConfig,
        physics_rate_hz: int,
        rng: np.random.Generator,
        ideal: bool = False,
    ) -> None:
        super().__init__(cfg.rate_hz, physics_rate_hz)
        self.bias = GaussMarkovError(
            0.0 if ideal else float(cfg.bias_sigma_m), float(cfg.bias_correlation_s)
        )
        self.noise_m = 0.0 if ideal else float(cfg.noise_m)
        self._rng = rng

    def sample(self, row: TruthRow) -> BaroSample:
        if self.bias.sigma == 0.0 and self.noise_m == 0.0:
            b, noise = self.bias.hold(row.t, 0.0), 0.0
        else:
            n1, n2 = self._rng.standard_normal(2).tolist()
            b = self.bias.step(row.t, n1)
            noise = self.noise_m * n2
        return BaroSample(row.t, row.imu_h + b + noise)

    def bias_series(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bias.series()
