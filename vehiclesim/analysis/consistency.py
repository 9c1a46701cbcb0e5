"""Does the virtual IMU agree with the navigation equations? (DESIGN.md section 3)

Error-free sensors on a drive: the project's SINS, started from the true state at t = 0
and fed the error-free IMU increments, must reproduce the truth of the IMU point; the
DR, fed the same gyros and the error-free radar speed with the true installation and
lever arms, must keep its attitude, and its position drifts only where the physics
breaks the non-holonomic constraint (side slip in turns, bumps). Used by
``scripts/check_consistency.py`` and the tests.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from align.dead_reckoning import DeadReckoning, DRState
from align.earth import radii
from align.messages import ImuSample, SpeedSample
from align.strapdown import NavState, Strapdown
from align.units import ARCSEC
from vehiclesim.scenario import Scenario, with_overrides
from vehiclesim.sensors.suite import SensorSuite
from vehiclesim.truth.truth_row import TruthRow


@dataclass(frozen=True)
class ConsistencyResult:
    """Largest errors over the drive against the IMU-point truth."""

    duration_s: float
    distance_km: float
    sins_attitude_arcsec: float
    sins_velocity_mps: float
    sins_position_m: float
    dr_attitude_arcsec: float
    dr_position_m: float  # horizontal, at the end
    dr_position_m_per_km: float

    def __str__(self) -> str:
        return (
            f"{self.duration_s:.0f} s, {self.distance_km:.2f} km: SINS max attitude "
            f'{self.sins_attitude_arcsec:.3f}", velocity {self.sins_velocity_mps:.4f} m/s, '
            f"position {self.sins_position_m:.3f} m; DR max attitude "
            f'{self.dr_attitude_arcsec:.3f}", end position {self.dr_position_m:.2f} m '
            f"({self.dr_position_m_per_km:.3f} m/km)"
        )


def _angle(C_true: np.ndarray, C_est: np.ndarray) -> float:
    c = (np.trace(C_true @ C_est.T) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _horizontal_m(lat: float, lon: float, lat_t: float, lon_t: float, h: float) -> float:
    R_M, R_N = radii(lat_t)
    return math.hypot((lat - lat_t) * (R_M + h), (lon - lon_t) * (R_N + h) * math.cos(lat_t))


def navigation_consistency(scenario: Scenario, rows: Iterable[TruthRow]) -> ConsistencyResult:
    """Run SINS and DR on the scenario's error-free sensors over ``rows`` (a truth stream
    starting at t = 0) and return the largest deviations from the truth."""
    scenario = with_overrides(scenario, **{"sensors.ideal": True})
    suite = SensorSuite(scenario, 0)
    imu_cfg, radar_cfg = scenario.sensors.imu, scenario.sensors.radar
    sins = dr = None
    speed = 0.0
    worst = dict.fromkeys(("sa", "sv", "sp", "da"), 0.0)
    distance = 0.0
    prev: TruthRow | None = None
    row: TruthRow | None = None
    dr_pos = 0.0
    for row in rows:
        if sins is None:
            sins = Strapdown(
                NavState(
                    row.t, row.C_b_n.copy(), row.imu_v_n.copy(), row.imu_lat, row.imu_lon, row.imu_h
                )
            )
            dr = DeadReckoning(
                DRState(row.t, row.C_b_n.copy(), row.imu_lat, row.imu_lon, row.imu_h),
                suite.true_errors.C_b_m.T,
                np.array(radar_cfg.lever_arm_m),
                np.array(imu_cfg.lever_arm_m),
            )
        if prev is not None:
            distance += float(np.linalg.norm(row.v_n[:2])) * (row.t - prev.t)
        prev = row
        for msg in suite.step(None, row):
            if isinstance(msg, SpeedSample) and msg.source == "radar":
                speed = msg.speed
            elif isinstance(msg, ImuSample):
                nav = sins.step(msg)
                d = dr.step(msg, speed)
                worst["sa"] = max(worst["sa"], _angle(row.C_b_n, nav.C_b_n))
                worst["sv"] = max(worst["sv"], float(np.linalg.norm(nav.v_n - row.imu_v_n)))
                pos = math.hypot(
                    _horizontal_m(nav.lat, nav.lon, row.imu_lat, row.imu_lon, row.imu_h),
                    nav.h - row.imu_h,
                )
                worst["sp"] = max(worst["sp"], pos)
                worst["da"] = max(worst["da"], _angle(row.C_b_n, d.C_b_n))
                dr_pos = _horizontal_m(d.lat, d.lon, row.imu_lat, row.imu_lon, row.imu_h)
    if row is None:
        raise ValueError("empty truth stream")
    km = distance / 1000.0
    return ConsistencyResult(
        duration_s=row.t,
        distance_km=km,
        sins_attitude_arcsec=worst["sa"] / ARCSEC,
        sins_velocity_mps=worst["sv"],
        sins_position_m=worst["sp"],
        dr_attitude_arcsec=worst["da"] / ARCSEC,
        dr_position_m=dr_pos,
        dr_position_m_per_km=dr_pos / km if km > 0 else math.nan,
    )
