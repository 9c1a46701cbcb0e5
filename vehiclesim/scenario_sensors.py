"""The scenario file's sensor and fault sections: the virtual sensors' true error
parameters (vehiclesim.sensors) and the faults injected into their messages
(vehiclesim.sensors.faults). Part of :mod:`vehiclesim.scenario`, which re-exports them."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from vehiclesim.scenario_base import FrozenModel, NonNegative, Vec3


class Imu(FrozenModel):
    rate_hz: Annotated[int, Field(ge=50, le=2000)] = 200
    lever_arm_m: Vec3 = (0.0, 1.35, 0.3)  # m frame, from the rear axle centre
    installation_arcmin: Vec3 = (3.0, 10.0, 5.0)  # b against m, about x, y, z
    gyro_bias_sigma_deg_per_h: NonNegative = 0.03
    gyro_arw_deg_per_sqrt_h: NonNegative = 0.003
    accel_bias_sigma_g: NonNegative = 1e-4
    accel_vrw_g_per_sqrt_hz: NonNegative = 1e-5
    gyro_scale_factor_sigma_ppm: NonNegative = 0.0
    accel_scale_factor_sigma_ppm: NonNegative = 0.0
    axis_misalignment_sigma_arcsec: NonNegative = 0.0
    # Full-scale range (the filter rejects samples at or beyond it; the saturation fault
    # reads it): typical of tactical FOG and automotive MEMS units
    gyro_range_deg_per_s: Annotated[float, Field(ge=50, le=5000)] = 400.0
    accel_range_g: Annotated[float, Field(ge=2, le=100)] = 16.0


Surface = Literal["ice", "snow", "wet", "gravel", "dry"]

# Mean return signal-to-noise ratio of a ground-speed radar by surface, dB: rough gravel
# scatters back strongly, smooth asphalt less (a smooth surface reflects the beam away
# like a mirror), water and ice least. Relative values, not a data sheet's: see
# vehiclesim.sensors.radar_geometry.
SURFACE_SNR_DB: dict[str, float] = {
    "gravel": 22.0,
    "snow": 16.0,
    "dry": 14.0,
    "wet": 8.0,
    "ice": 2.0,
}


class Radar(FrozenModel):
    """Doppler ground-speed radar (vehiclesim.sensors.radar). ``geometry``: "axis" the
    speed along the vehicle axis y_m itself (no beam, every sample valid); "single" one
    beam at ``depression_deg`` below the vehicle's x-y plane and ``azimuth_deg`` from
    its forward axis (+ left), converted to ground speed assuming level ground; "janus"
    two beams, forward and aft at the same depression, their difference. With a beam
    the return depends on the surface under its footprint (``surface_snr_db``, with
    fading): below ``snr_threshold_db`` the sample is flagged invalid; the noise scales
    as 1 / sqrt(SNR), ``noise_mps`` (ground speed, one beam) at ``snr_reference_db``."""

    rate_hz: Annotated[int, Field(ge=1, le=1000)] = 50
    lever_arm_m: Vec3 = (0.0, 2.5, 0.2)  # m frame, from the rear axle centre
    scale_factor_sigma: Annotated[float, Field(ge=0, le=0.1)] = 1e-3  # Markov, steady
    scale_factor_correlation_s: Annotated[float, Field(gt=0, le=1e5)] = 300.0
    noise_mps: Annotated[float, Field(ge=0, le=5)] = 0.1
    geometry: Literal["axis", "single", "janus"] = "axis"
    depression_deg: Annotated[float, Field(ge=10, le=80)] = 35.0
    azimuth_deg: Annotated[float, Field(ge=-60, le=60)] = 0.0  # single beam, + left
    mount_height_m: Annotated[float, Field(ge=0.1, le=3)] = 0.55  # above the road, m
    surface_snr_db: dict[Surface, Annotated[float, Field(ge=-30, le=60)]] = SURFACE_SNR_DB
    snr_reference_db: Annotated[float, Field(ge=-30, le=60)] = 14.0
    snr_threshold_db: Annotated[float, Field(ge=-30, le=60)] = 6.0
    fading_sigma_db: Annotated[float, Field(ge=0, le=20)] = 3.0
    fading_length_m: Annotated[float, Field(gt=0, le=100)] = 0.5  # along the track

    @field_validator("surface_snr_db", mode="before")
    @classmethod
    def _surfaces(cls, value: object) -> object:
        # a file names only the surfaces it changes; the others keep their defaults
        return {**SURFACE_SNR_DB, **value} if isinstance(value, dict) else value


class Odometer(FrozenModel):
    rate_hz: Annotated[int, Field(ge=1, le=1000)] = 50
    scale_factor_sigma: Annotated[float, Field(ge=0, le=0.1)] = 2e-3
    noise_mps: Annotated[float, Field(ge=0, le=5)] = 0.02


class Baro(FrozenModel):
    rate_hz: Annotated[int, Field(ge=1, le=200)] = 10
    noise_m: Annotated[float, Field(ge=0, le=20)] = 0.5
    bias_sigma_m: Annotated[float, Field(ge=0, le=100)] = 2.0
    bias_correlation_s: Annotated[float, Field(gt=0, le=1e6)] = 3600.0


class Sensors(FrozenModel):
    ideal: bool = False  # every error source off: the consistency tests use this
    imu: Imu = Imu()
    radar: Radar = Radar()
    odometer: Odometer = Odometer()
    baro: Baro = Baro()


class FaultInterval(FrozenModel):
    """A stretch of time, s from the start of the run."""

    t_s: NonNegative
    duration_s: Annotated[float, Field(gt=0, le=3600)]


class RadarOutliers(FrozenModel):
    """Radar samples replaced by the true reading plus or minus ``magnitude_mps`` (random
    sign): at the given ``times_s`` (the first sample at or after each) and at random with
    ``rate_per_s`` (Poisson, per second, seeded from the run)."""

    times_s: list[NonNegative] = []
    rate_per_s: Annotated[float, Field(ge=0, le=50)] = 0.0
    magnitude_mps: Annotated[float, Field(gt=0, le=1000)] = 2.0


class ImuSpikes(FrozenModel):
    """One IMU sample (the first at or after each time) with ``gyro_rad`` added to every
    angle increment and ``accel_mps`` to every velocity increment."""

    times_s: list[NonNegative] = []
    gyro_rad: Annotated[float, Field(ge=0, le=1e300)] = 0.1
    accel_mps: Annotated[float, Field(ge=0, le=1e300)] = 0.0


class ImuSaturation(FaultInterval):
    """The gyros and/or accelerometers read their range limit (sign of the true reading,
    every axis) over the interval."""

    sensor: Literal["gyro", "accel", "both"] = "gyro"


class Faults(FrozenModel):
    """Sensor faults injected into the messages (vehiclesim.sensors.faults); none by
    default."""

    radar_dropouts: list[FaultInterval] = []  # no radar samples
    radar_outliers: RadarOutliers = RadarOutliers()
    imu_spikes: ImuSpikes = ImuSpikes()
    imu_saturation: list[ImuSaturation] = []
    imu_gaps: list[FaultInterval] = []  # no IMU samples
    baro_gaps: list[FaultInterval] = []  # no barometer samples

    @property
    def any(self) -> bool:
        r = self.radar_outliers
        return bool(
            self.radar_dropouts
            or r.times_s
            or r.rate_per_s > 0.0
            or self.imu_spikes.times_s
            or self.imu_saturation
            or self.imu_gaps
            or self.baro_gaps
        )
