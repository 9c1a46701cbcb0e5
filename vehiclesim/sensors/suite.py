"""All virtual sensors of a scenario, stepped together once per physics step."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.scenario import Scenario
from vehiclesim.sensors.baro import VirtualBaro
from vehiclesim.sensors.faults import FaultInjector, injector_for
from vehiclesim.sensors.imu import VirtualImu
from vehiclesim.sensors.imu_errors import ImuErrors
from vehiclesim.sensors.odometer import DEFAULT_WHEEL_RADIUS_M, VirtualOdometer
from vehiclesim.sensors.radar import VirtualRadar
from vehiclesim.truth.builder import ARCMIN, C_b_m_from_installation
from vehiclesim.truth.truth_row import TruthRow
from vehiclesim.truth.types import ChassisState

SENSOR_NAMES = ("imu", "radar", "odometer", "baro")

RngSpec = (
    int | np.random.SeedSequence | np.random.Generator | Mapping[str, np.random.Generator] | None
)


def sensor_generators(rng: RngSpec, default_seed: int = 0) -> dict[str, np.random.Generator]:
    """One independent Generator per sensor (so adding draws to one sensor never changes
    another's). ``rng``: an int seed or SeedSequence (children spawned), a Generator
    (``spawn``), a mapping name -> Generator, or None (``default_seed``)."""
    if isinstance(rng, Mapping):
        return {n: rng[n] for n in SENSOR_NAMES}
    if isinstance(rng, np.random.Generator):
        return dict(zip(SENSOR_NAMES, rng.spawn(len(SENSOR_NAMES)), strict=True))
    ss = (
        rng
        if isinstance(rng, np.random.SeedSequence)
        else np.random.SeedSequence(default_seed if rng is None else int(rng))
    )
    return {n: np.random.default_rng(c) for n, c in zip(SENSOR_NAMES, ss.spawn(4), strict=True)}


@dataclass(frozen=True)
class TrueSensorErrors:
    """What the sensors really did (evaluation only; the aligner never sees it).

    imu                  : the drawn :class:`ImuErrors`
    installation_rad     : (3,) alpha of b against m (geometry, also in ideal runs)
    C_b_m                : (3, 3) ``rotation_matrix_from_rotvec(installation_rad)``
    odometer_scale_factor: the drawn constant
    radar, baro          : the sensor objects; ``radar.dK_series()`` and
                           ``baro.bias_series()`` give the time series so far
    """

    imu: ImuErrors
    installation_rad: np.ndarray
    C_b_m: np.ndarray
    odometer_scale_factor: float
    radar: VirtualRadar
    baro: VirtualBaro


class SensorSuite:
    """``step(chassis_state, truth_row)`` -> the messages emitted at this physics step,
    in order IMU, radar, odometer, baro (all carry the same time stamp).

    ``ideal``: None takes ``scenario.sensors.ideal``; True switches every sensor error
    off (the installation angles stay: they are geometry).
    """

    def __init__(
        self,
        scenario: Scenario,
        rng: RngSpec = None,
        ideal: bool | None = None,
        wheel_radius_m: float = DEFAULT_WHEEL_RADIUS_M,
    ) -> None:
        ideal = scenario.sensors.ideal if ideal is None else bool(ideal)
        self.ideal = ideal
        gens = sensor_generators(rng, scenario.seed)
        s = scenario.sensors
        rate = scenario.physics.rate_hz
        self.imu = VirtualImu(s.imu, rate, gens["imu"], ideal)
        self.radar = VirtualRadar(s.radar, rate, gens["radar"], ideal, scenario)
        self.odometer = VirtualOdometer(s.odometer, rate, gens["odometer"], ideal, wheel_radius_m)
        self.baro = VirtualBaro(s.baro, rate, gens["baro"], ideal)
        # the scenario's [faults] (None without any); its Generator is spawned from the
        # radar's, which spawning leaves unchanged
        self.faults: FaultInjector | None = (
            injector_for(
                scenario.faults,
                s.imu.rate_hz,
                s.radar.rate_hz,
                s.imu.gyro_range_deg_per_s,
                s.imu.accel_range_g,
                gens["radar"].spawn(1)[0],
            )
            if scenario.faults.any
            else None
        )
        alpha = np.asarray(s.imu.installation_arcmin, dtype=float) * ARCMIN
        self.true_errors = TrueSensorErrors(
            self.imu.errors,
            alpha,
            C_b_m_from_installation(s.imu.installation_arcmin),
            self.odometer.scale_factor,
            self.radar,
            self.baro,
        )

    def step(
        self, chassis_state: ChassisState | None, truth_row: TruthRow
    ) -> list[ImuSample | SpeedSample | BaroSample]:
        """Messages of this step. ``chassis_state`` is accepted for symmetry with the
        physics loop; everything needed is in ``truth_row`` (built from it)."""
        out: list[ImuSample | SpeedSample | BaroSample] = []
        for sensor in (self.imu, self.radar, self.odometer, self.baro):
            m = sensor.step(truth_row)
            if m is not None:
                out.append(m)
        return out if self.faults is None else self.faults.apply(out)
