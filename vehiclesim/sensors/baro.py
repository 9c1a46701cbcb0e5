"""Virtual barometric altimeter: height of the IMU point + slowly drifting bias + noise.

    h_meas = h_imu + b(t) + sigma_h n,   b: first-order Gauss-Markov (sigma, tau),

exactly discretised and started from its stationary distribution.
"""

from __future__ import annotations

import numpy as np

from align.messages import BaroSample
from vehiclesim.scenario import Baro as BaroConfig
from vehiclesim.sensors.base import DecimatingSensor, GaussMarkovError
from vehiclesim.truth.truth_log import TruthColumns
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
        return self._emit([row.t], [row.imu_h])[0]

    def sample_block(self, truth: TruthColumns, rows: range) -> list[BaroSample]:
        return self._emit(truth.scalars[rows, 0].tolist(), truth.scalars[rows, 6].tolist())

    def _emit(self, t: list[float], h: list[float]) -> list[BaroSample]:
        """The samples at times ``t`` (s) of the IMU point's heights ``h`` (m), the bias
        and the noise drawn in order."""
        if self.bias.sigma == 0.0 and self.noise_m == 0.0:
            hold = self.bias.hold
            return [BaroSample(ti, hi + hold(ti, 0.0) + 0.0) for ti, hi in zip(t, h, strict=True)]
        draws = self._rng.standard_normal((len(t), 2))
        bias = self.bias.steps(t, draws[:, 0].tolist())
        noise = (self.noise_m * draws[:, 1]).tolist()
        return [
            BaroSample(ti, hi + bi + ni) for ti, hi, bi, ni in zip(t, h, bias, noise, strict=True)
        ]

    def bias_series(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bias.series()
