"""Units at the edges: the factors between SI/radians inside and what people read.

Everything inside the project is SI with angles in radians. Scenario files, summaries,
tables and plots use the units of the field (arcminutes for misalignment, deg/h for gyro
drift, micro-g for accelerometer bias, ppm for scale factors); these are the only
definitions of those factors.
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0  # rad per degree
ARCMIN = DEG / 60.0  # rad per arcminute
ARCSEC = DEG / 3600.0  # rad per arcsecond
G0 = 9.80665  # m/s^2, standard gravity: the "g" of sensor specifications (not local gravity)

RAD_TO_ARCMIN = 180.0 / math.pi * 60.0
RADPS_TO_DEGPH = 180.0 / math.pi * 3600.0  # rad/s -> deg/h
MPS2_TO_UG = 1e6 / G0  # m/s^2 -> micro-g
