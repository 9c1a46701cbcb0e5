"""Sensor faults of a scenario's ``[faults]`` section, applied to the emitted messages.

Pure functions on messages (:func:`in_intervals`, :func:`saturate`, :func:`spike`,
:func:`offset_speed`) and a :class:`FaultInjector` that :class:`~vehiclesim.sensors.suite.
SensorSuite` calls once per physics step with that step's messages. Random outliers draw
from a Generator of their own (spawned from the run's radar stream, which it leaves
unchanged), so a run with faults is as reproducible as one without.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.scenario import FaultInterval, Faults

Message = ImuSample | SpeedSample | BaroSample


def in_intervals(t: float, intervals: Sequence[FaultInterval]) -> bool:
    """Whether ``t`` (s) falls in any ``[t_s, t_s + duration_s)``."""
    return any(iv.t_s <= t < iv.t_s + iv.duration_s for iv in intervals)


def saturate(
    s: ImuSample, dt: float, gyro_range: float, accel_range: float, sensor: str
) -> ImuSample:
    """The sample as a saturated unit reads it over ``dt`` s: every axis of the ``sensor``
    ("gyro", "accel", "both") at its range (rad/s, m/s^2) times dt, sign of the truth."""
    dth, dv = s.dtheta_b, s.dv_b
    if sensor in ("gyro", "both"):
        dth = np.where(dth < 0.0, -1.0, 1.0) * gyro_range * dt
    if sensor in ("accel", "both"):
        dv = np.where(dv < 0.0, -1.0, 1.0) * accel_range * dt
    return ImuSample(s.t, dth, dv)


def spike(s: ImuSample, gyro_rad: float, accel_mps: float) -> ImuSample:
    """``gyro_rad`` added to every angle increment, ``accel_mps`` to every velocity one."""
    return ImuSample(s.t, s.dtheta_b + gyro_rad, s.dv_b + accel_mps)


def offset_speed(s: SpeedSample, offset_mps: float) -> SpeedSample:
    """The sample with its speed offset; its time, source and validity flag kept."""
    return dataclasses.replace(s, speed=s.speed + offset_mps)


class FaultInjector:
    """``apply(messages)`` -> the messages with the faults of ``faults`` at their time.

    imu_rate_hz, radar_rate_hz: the sensors' rates (the increments' interval, the outlier
    probability per sample); gyro_range (rad/s), accel_range (m/s^2): the IMU's range.
    """

    def __init__(
        self,
        faults: Faults,
        imu_rate_hz: float,
        radar_rate_hz: float,
        gyro_range: float,
        accel_range: float,
        rng: np.random.Generator,
    ) -> None:
        self.f = faults
        self._imu_dt = 1.0 / imu_rate_hz
        self._p_outlier = faults.radar_outliers.rate_per_s / radar_rate_hz
        self._ranges = (gyro_range, accel_range)
        self._rng = rng
        self._spikes = sorted(faults.imu_spikes.times_s)
        self._outliers = sorted(faults.radar_outliers.times_s)
        self.log: list[tuple[float, str]] = []  # what was injected (t, kind)

    def apply(self, messages: list[Message]) -> list[Message]:
        out: list[Message] = []
        for m in messages:
            m2 = self._one(m)
            if m2 is not None:
                out.append(m2)
        return out

    def _due(self, times: list[float], t: float) -> bool:
        if times and times[0] <= t + 1e-9:
            while times and times[0] <= t + 1e-9:
                times.pop(0)
            return True
        return False

    def _one(self, m: Message) -> Message | None:
        f, t = self.f, m.t
        if isinstance(m, ImuSample):
            if in_intervals(t, f.imu_gaps):
                self.log.append((t, "imu_gap"))
                return None
            for iv in f.imu_saturation:
                if iv.t_s <= t < iv.t_s + iv.duration_s:
                    self.log.append((t, "imu_saturation"))
                    m = saturate(m, self._imu_dt, *self._ranges, iv.sensor)
            if self._due(self._spikes, t):
                self.log.append((t, "imu_spike"))
                m = spike(m, f.imu_spikes.gyro_rad, f.imu_spikes.accel_mps)
            return m
        if isinstance(m, SpeedSample) and m.source == "radar":
            if in_intervals(t, f.radar_dropouts):
                self.log.append((t, "radar_dropout"))
                return None
            hit = self._due(self._outliers, t)
            if self._p_outlier > 0.0 and self._rng.random() < self._p_outlier:
                hit = True
            if hit:
                sign = 1.0 if self._rng.random() < 0.5 else -1.0
                self.log.append((t, "radar_outlier"))
                return offset_speed(m, sign * f.radar_outliers.magnitude_mps)
            return m
        if isinstance(m, BaroSample) and in_intervals(t, f.baro_gaps):
            self.log.append((t, "baro_gap"))
            return None
        return m


def injector_for(
    faults: Faults,
    imu_rate_hz: float,
    radar_rate_hz: float,
    gyro_range_deg_per_s: float,
    accel_range_g: float,
    rng: np.random.Generator,
) -> FaultInjector | None:
    """The injector, or None when no fault is configured (the messages pass untouched)."""
    if not faults.any:
        return None
    return FaultInjector(
        faults,
        imu_rate_hz,
        radar_rate_hz,
        math.radians(gyro_range_deg_per_s),
        accel_range_g * 9.80665,
        rng,
    )
