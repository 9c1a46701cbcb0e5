"""The information limit of a drive: what an ideal filter could know on that very path.

The filter's covariance is linearised at its own estimates and shaped by its gating; the
limit here is the covariance of the same filter model (the scenario's sensor sigmas and
measurement set) run on the drive's own truth with error-free sensors, starting from the
true navigation state with the coarse alignment's prior, and no installation angles, so
every F and H is evaluated at the truth. Nothing but the information in the motion
limits it, so a filter whose sigma sits far above it is wasting information, and one
far below it is overconfident.

What the physics does to the constraint (side slip, body bounce) still reaches the
measurements as residuals; at the sub-arcminute scale of the estimates they move the
linearisation point negligibly.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from align.strapdown import NavState
from vehiclesim.pipeline.filter_config import aligner_config
from vehiclesim.pipeline.frames import Estimate, Frame, RunResult
from vehiclesim.pipeline.loop import drive
from vehiclesim.pipeline.run import is_rigid_chassis
from vehiclesim.pipeline.sensing import sensed_frames
from vehiclesim.pipeline.session import KnownStart
from vehiclesim.pipeline.sources import SavedTruthSource
from vehiclesim.scenario import Scenario, with_overrides
from vehiclesim.sensors.suite import SensorSuite


@dataclass(frozen=True)
class InformationLimit:
    """1-sigma histories of the ideal filter on one drive, at the filter's update rate.

    t (N,) s; phi_sigma (N, 3) rad, E N U; alpha_sigma (N, 3) rad, about x y z;
    eps_sigma (N, 3) rad/s; nabla_sigma (N, 3) m/s^2; dk_sigma (N,).
    """

    t: np.ndarray
    phi_sigma: np.ndarray
    alpha_sigma: np.ndarray
    eps_sigma: np.ndarray
    nabla_sigma: np.ndarray
    dk_sigma: np.ndarray

    def at(self, t: float) -> dict[str, np.ndarray]:
        """The sigmas at the last update at or before ``t`` (s)."""
        i = max(0, int(np.searchsorted(self.t, t + 1e-9)) - 1)
        return {
            "phi": self.phi_sigma[i],
            "alpha": self.alpha_sigma[i],
            "eps": self.eps_sigma[i],
            "nabla": self.nabla_sigma[i],
            "dk": np.array([self.dk_sigma[i]]),
        }


class _SigmaCollector:
    def __init__(self) -> None:
        self.rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]] = []

    def on_frame(self, frame: Frame) -> None:
        pass

    def on_estimate(self, estimate: Estimate) -> None:
        f = estimate.filter
        self.rows.append((f.t, f.phi_sigma, f.alpha_sigma, f.eps_sigma, f.nabla_sigma, f.dK_sigma))

    def close(self, result: RunResult | None) -> None:
        pass


def information_limit(scenario: Scenario, truth_npz: str | Path) -> InformationLimit:
    """The limit on the drive saved in ``truth_npz`` (a run's ``truth_physics.npz``)."""
    ideal = with_overrides(
        scenario, **{"sensors.ideal": True, "sensors.imu.installation_arcmin": [0.0, 0.0, 0.0]}
    )
    o = ideal.origin
    origin = (math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m)
    steps = SavedTruthSource(truth_npz, origin).steps()
    first = next(steps)
    row = first.row
    start = KnownStart(NavState(row.t, row.C_b_n, row.imu_v_n, row.imu_lat, row.imu_lon, row.imu_h))
    suite = SensorSuite(ideal, np.random.SeedSequence(0))
    frames = sensed_frames(itertools.chain([first], steps), suite, origin)
    collector = _SigmaCollector()
    drive(
        frames,
        start,
        aligner_config(scenario, rigid_chassis=is_rigid_chassis(None, truth_npz)),
        ideal.sensors.imu.rate_hz,
        [collector],
        ideal.duration_s,
    )
    t, phi, alpha, eps, nabla, dk = zip(*collector.rows, strict=True)
    return InformationLimit(
        np.array(t), np.array(phi), np.array(alpha), np.array(eps), np.array(nabla), np.array(dk)
    )
