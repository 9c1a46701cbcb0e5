"""Virtual wheel odometer: speed from the driven (rear) wheels' spin.

    V_meas = (1 + s) r_wheel (omega_rl + omega_rr) / 2 + sigma_v n

with a constant scale factor error ``s`` (drawn per run, sigma
``sensors.odometer.scale_factor_sigma``) and white noise. Wheel spin and lock corrupt
it, which is what the radar is compared against.
"""

from __future__ import annotations

import numpy as np

from align.messages import SpeedSample
from vehiclesim.physics.vehicle import VehicleParams
from vehiclesim.scenario import Odometer as OdometerConfig
from vehiclesim.sensors.base import DecimatingSensor
from vehiclesim.truth.truth_log import TruthColumns
from vehiclesim.truth.truth_row import TruthRow

# the project's car (VehicleParams, checked against the URDF by the world)
DEFAULT_WHEEL_RADIUS_M = VehicleParams().wheel_radius
_RL, _RR = 2, 3  # indices in WHEEL_NAMES


class VirtualOdometer(DecimatingSensor[SpeedSample]):
    """Feed every physics step's TruthRow; get an odometer SpeedSample at its rate."""

    name = "odometer"

    def __init__(
        self,
        cfg: OdometerConfig,
        physics_rate_hz: int,
        rng: np.random.Generator,
        ideal: bool = False,
        wheel_radius_m: float = DEFAULT_WHEEL_RADIUS_M,
    ) -> None:
        super().__init__(cfg.rate_hz, physics_rate_hz)
        self.wheel_radius_m = float(wheel_radius_m)
        self.scale_factor = 0.0 if ideal else float(rng.normal(0.0, cfg.scale_factor_sigma))
        self.noise_mps = 0.0 if ideal else float(cfg.noise_mps)
        self._rng = rng

    def sample(self, row: TruthRow) -> SpeedSample:
        w = row.wheels.omega
        return self._emit([row.t], [float(w[_RL] + w[_RR])])[0]

    def sample_block(self, truth: TruthColumns, rows: range) -> list[SpeedSample]:
        w = truth.wheels.omega[rows]
        return self._emit(truth.scalars[rows, 0].tolist(), (w[:, _RL] + w[:, _RR]).tolist())

    def _emit(self, t: list[float], spin: list[float]) -> list[SpeedSample]:
        """The samples at times ``t`` (s) of the rear wheels' summed spin (rad/s), the
        noise drawn in order."""
        r, k = self.wheel_radius_m, 1.0 + self.scale_factor
        v = [0.5 * s * r * k for s in spin]
        if self.noise_mps:
            draws = self._rng.standard_normal(len(t)).tolist()
            v = [vi + self.noise_mps * n for vi, n in zip(v, draws, strict=True)]
        return [SpeedSample(ti, vi, "odometer") for ti, vi in zip(t, v, strict=True)]
