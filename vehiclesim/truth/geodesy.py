"""Geodetic positions drawn in the flat world frame w (x East, y North, z Up)."""

from __future__ import annotations

import functools
import math

import numpy as np

from align.earth import radii

Origin = tuple[float, float, float]  # lat rad, lon rad, h m


def local_xy(lat: float, lon: float, h: float, origin: Origin) -> np.ndarray:
    """(3,) m: geodetic (rad, rad, m) -> E, N, U about ``origin`` on the tangent plane of
    its radii (for drawing paths in one frame; exact enough over a 10 km route to see
    metre-level differences between navigators)."""
    lat0, lon0, h0 = origin
    north, east, cos_lat0 = _plane(lat0, h0)
    return np.array([(lon - lon0) * east * cos_lat0, (lat - lat0) * north, h - h0])


@functools.lru_cache(maxsize=16)
def _plane(lat0: float, h0: float) -> tuple[float, float, float]:
    """``R_M + h0``, ``R_N + h0``, ``cos(lat0)`` of an origin: a run draws every step about
    one origin, and the radii cost more than the rest of :func:`local_xy`."""
    R_M, R_N = radii(lat0)
    return R_M + h0, R_N + h0, math.cos(lat0)
