"""Sensor messages: what the aligner consumes, live or from a log.

Each message carries its own time stamp ``t`` (s, sensor clock = simulation time).
Increments are over the interval ending at ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ImuSample:
    """Angle and velocity increments over (t - dt, t], IMU frame b.

    dtheta_b : ndarray, shape (3,), rad
    dv_b     : ndarray, shape (3,), m/s (integral of specific force)
    """

    t: float
    dtheta_b: np.ndarray
    dv_b: np.ndarray


@dataclass(frozen=True, slots=True)
class SpeedSample:
    """Speed along the vehicle's forward axis y_m, m/s (signed: negative reversing).

    ``source`` names the sensor: ``"radar"`` (Doppler, speed over ground at the radar's
    mounting point) or ``"odometer"`` (wheel spin, corrupted by wheel slip). ``valid``:
    the sensor's own flag; False (a radar without a usable return) means ``speed`` is not
    a measurement and the aligner does not use it.
    """

    t: float
    speed: float
    source: str = "radar"
    valid: bool = True


@dataclass(frozen=True, slots=True)
class BaroSample:
    """Barometric height above the ellipsoid, m."""

    t: float
    height: float
