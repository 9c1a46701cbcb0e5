"""Geodetic positions drawn in the flat world frame w (x East, y North, z Up)."""

from __future__ import annotations

import math

import numpy as np

from align.earth import radii

Origin = tuple[float, float, float]  # lat rad, lon rad, h m


def local_xy(lat: float, lon: float, h: float, origin: Origin) -> np.ndarray:
    """(3,) m: geodetic (rad, rad, m) -> E, N, U about ``origin`` on the tangent plane of
    its radii (for drawing paths in one frame; exact enough over a 10 km route to see
    metre-level differences between navigators)."""
    lat0, lon0, h0 = origin
    R_M, R_N = radii(lat0)
    return np.array([(lon - lon0) * (R_N + h0) * math.cos(lat0), (lat - lat0) * (R_M + h0), h - h0])
