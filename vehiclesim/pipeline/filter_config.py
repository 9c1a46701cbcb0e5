"""The filter's model of a scenario: its sensor sigmas (the belief, never the drawn truth),
lever arms and switches, as an :class:`~align.aligner_config.AlignerConfig`.

A scenario may set a sensor error to zero (``sensors.ideal``, or a perfect sensor in a
study). The filter cannot take a zero: a state with zero prior and zero process noise
makes the covariance singular and the Cholesky of the innovation covariance fail, and a
zero measurement noise claims information no real sensor has. So every sigma the filter
uses is at least the floor below, each far below the sensor grades the tool models (the
paper's grades are 30 to 1000 times larger), so a floor never changes a realistic run.
"""

from __future__ import annotations

import dataclasses
import math

from align.aligner_config import AlignerConfig
from align.coarse import static_coarse_accuracy
from align.units import DEG, G0
from vehiclesim.scenario import Scenario

GYRO_DRIFT_FLOOR_DEG_PER_H = 1e-4  # 1/300 of the paper's 0.03 deg/h
GYRO_ARW_FLOOR_DEG_PER_SQRT_H = 1e-5  # 1/300 of 0.003 deg/sqrt(h)
ACCEL_BIAS_FLOOR_G = 1e-6  # 1/100 of 1e-4 g
ACCEL_VRW_FLOOR_G_PER_SQRT_HZ = 1e-7  # 1/100 of 1e-5 g/sqrt(Hz)
SPEED_NOISE_FLOOR_MPS = 0.01  # 1/10 of the radar's 0.1 m/s: quantisation of a real unit
SCALE_FACTOR_FLOOR = 1e-5  # 10 ppm, 1/100 of the radar's 1e-3
ATTITUDE_PRIOR_FLOOR_DEG = 0.05  # 3': a given coarse error of zero is still a coarse error
POSITION_PRIOR_FLOOR_M = 1.0  # the given protocol's 15 m may be set to zero
BARO_NOISE_FLOOR_M = 0.05
BARO_BIAS_FLOOR_M = 0.01  # a state with no prior and no process noise is singular
# The static coarse alignment's own accuracy, floored like the sensors it comes from
COARSE_ACCEL_BIAS_FLOOR_G = 1e-5
COARSE_GYRO_DRIFT_FLOOR_DEG_PER_H = 1e-3
COARSE_PRIOR_MARGIN = 2.0  # a 1 deg prior on an 8' heading lets the first few radar
# innovations tilt the SINS by ~10'; twice the computed accuracy keeps it honest
ODOMETER_SCALE_FACTOR_TAU_S = 1e5  # the wheel radius changes over hours, not minutes


def aligner_config(scenario: Scenario, rigid_chassis: bool = False) -> AlignerConfig:
    """The filter model for ``scenario``: its sigmas with the floors above, lever arms
    from the scenario, switches from ``[alignment]``. A ``rigid_chassis`` (an analytic
    body moved along its path, or the replay of one) has no tyres to slip and no
    suspension to squat: the constraint's known deviation is zero there."""
    s, a = scenario.sensors, scenario.alignment
    odometer = a.aiding == "odometer"
    speed = s.odometer if odometer else s.radar
    config = AlignerConfig(
        gyro_drift_sigma=max(s.imu.gyro_bias_sigma_deg_per_h, GYRO_DRIFT_FLOOR_DEG_PER_H)
        * DEG
        / 3600.0,
        gyro_arw=max(s.imu.gyro_arw_deg_per_sqrt_h, GYRO_ARW_FLOOR_DEG_PER_SQRT_H) * DEG / 60.0,
        accel_bias_sigma=max(s.imu.accel_bias_sigma_g, ACCEL_BIAS_FLOOR_G) * G0,
        accel_vrw=max(s.imu.accel_vrw_g_per_sqrt_hz, ACCEL_VRW_FLOOR_G_PER_SQRT_HZ) * G0,
        speed_noise=max(speed.noise_mps, SPEED_NOISE_FLOOR_MPS),
        speed_rate_hz=float(speed.rate_hz),
        scale_factor_sigma=max(speed.scale_factor_sigma, SCALE_FACTOR_FLOOR),
        scale_factor_tau=(
            ODOMETER_SCALE_FACTOR_TAU_S if odometer else s.radar.scale_factor_correlation_s
        ),
        attitude_sigma=initial_attitude_sigma(scenario),
        position_sigma=max(a.initial_position_error_m, POSITION_PRIOR_FLOOR_M),
        baro_noise=max(s.baro.noise_m, BARO_NOISE_FLOOR_M),
        baro_bias_sigma=max(s.baro.bias_sigma_m, BARO_BIAS_FLOOR_M),
        baro_bias_tau=s.baro.bias_correlation_s,
        r_imu_m=tuple(s.imu.lever_arm_m),
        # the odometer measures at the rear axle centre, the origin of m
        r_sensor_m=(0.0, 0.0, 0.0) if odometer else tuple(s.radar.lever_arm_m),
        use_attitude_difference=a.use_attitude_difference,
        use_velocity_difference=a.use_velocity_difference,
        use_nhc=a.use_nhc,
        use_baro=a.use_baro,
        gate_probability=a.gate_probability,
        gating=a.gating,
        nhc_road_friction=a.road_friction,
        nhc_correlation_updates=a.constraint_correlation_updates,
        update_rate_hz=a.update_rate_hz,
        aiding=a.aiding,
        gyro_range=s.imu.gyro_range_deg_per_s * DEG,
        accel_range=s.imu.accel_range_g * G0,
    )
    if rigid_chassis:
        config = dataclasses.replace(config, nhc_squat_gain=0.0, nhc_expected_slip_gain=0.0)
    return config


def initial_attitude_sigma(scenario: Scenario) -> tuple[float, float, float]:
    """E, N, U sigma (rad) of the coarse attitude the fine alignment starts from: the
    given coarse error's size, or the static coarse alignment's own accuracy (times
    :data:`COARSE_PRIOR_MARGIN`, heading at most 90 deg)."""
    a, imu = scenario.alignment, scenario.sensors.imu
    if a.coarse == "given":
        return tuple(
            max(abs(x), ATTITUDE_PRIOR_FLOOR_DEG) * DEG for x in a.initial_attitude_error_deg
        )
    level, heading = static_coarse_accuracy(
        max(imu.accel_bias_sigma_g, COARSE_ACCEL_BIAS_FLOOR_G),
        imu.accel_vrw_g_per_sqrt_hz,
        max(imu.gyro_bias_sigma_deg_per_h, COARSE_GYRO_DRIFT_FLOOR_DEG_PER_H),
        imu.gyro_arw_deg_per_sqrt_h,
        a.coarse_duration_s,
        math.radians(scenario.origin.lat_deg),
    )
    level *= COARSE_PRIOR_MARGIN
    return (level, level, min(COARSE_PRIOR_MARGIN * heading, math.pi / 2))
