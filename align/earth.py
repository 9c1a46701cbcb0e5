"""WGS-84 Earth model: radii, normal gravity, Earth rate, transport rate.

All functions are pure, take SI units and radians, and resolve vectors in the local
ENU frame n (see the package docstring).
"""

from __future__ import annotations

import numpy as np

A = 6378137.0  # semi-major axis, m
F = 1.0 / 298.257223563  # flattening
B = A * (1.0 - F)  # semi-minor axis, m
E2 = F * (2.0 - F)  # first eccentricity squared
OMEGA_IE = 7.292115e-5  # Earth rotation rate, rad/s
GM = 3.986004418e14  # geocentric gravitational constant, m^3/s^2

# Somigliana normal gravity (NIMA TR8350.2, 2000).
G_EQUATOR = 9.7803253359  # m/s^2
G_POLE = 9.8321849378  # m/s^2
_K_SOMIGLIANA = B * G_POLE / (A * G_EQUATOR) - 1.0
_M = OMEGA_IE**2 * A**2 * B / GM


def radii(lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature ``(R_M, R_N)`` in m."""
    s2 = np.sin(lat) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    R_N = A / w
    R_M = A * (1.0 - E2) / w**3
    return R_M, R_N


def gravity(lat: float, h: float) -> float:
    """Magnitude of normal gravity at geodetic latitude ``lat`` and height ``h``, m/s^2.

    Somigliana's closed formula on the ellipsoid, with the second-order free-air term
    of NIMA TR8350.2 (eq. 4-3) for the height.
    """
    s2 = np.sin(lat) ** 2
    g0 = G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 * h**2 / A**2)


def gravity_n(lat: float, h: float) -> np.ndarray:
    """Normal gravity vector ``g_n = [0, 0, -g]``, shape (3,), m/s^2, ENU."""
    return np.array([0.0, 0.0, -gravity(lat, h)])


def omega_ie_n(lat: float) -> np.ndarray:
    """Earth rate resolved in ENU, shape (3,), rad/s."""
    return np.array([0.0, OMEGA_IE * np.cos(lat), OMEGA_IE * np.sin(lat)])


def omega_en_n(lat: float, h: float, v_n: np.ndarray) -> np.ndarray:
    """Transport rate of ENU over the ellipsoid, shape (3,), rad/s."""
    R_M, R_N = radii(lat)
    v_e, v_nn = v_n[0], v_n[1]
    return np.array(
        [-v_nn / (R_M + h), v_e / (R_N + h), v_e * np.tan(lat) / (R_N + h)]
    )


def geodetic_rates(lat: float, h: float, v_n: np.ndarray) -> np.ndarray:
    """``[dlat/dt, dlon/dt, dh/dt]`` from the ENU velocity (curvilinear equations)."""
    R_M, R_N = radii(lat)
    return np.array(
        [v_n[1] / (R_M + h), v_n[0] / ((R_N + h) * np.cos(lat)), v_n[2]]
    )


def ecef_from_geodetic(lat: float, lon: float, h: float) -> np.ndarray:
    """ECEF position, shape (3,), m."""
    _, R_N = radii(lat)
    cl = np.cos(lat)
    return np.array(
        [
            (R_N + h) * cl * np.cos(lon),
            (R_N + h) * cl * np.sin(lon),
            (R_N * (1.0 - E2) + h) * np.sin(lat),
        ]
    )


def C_n_e(lat: float, lon: float) -> np.ndarray:
    """Rotation projecting ENU vectors at (lat, lon) into ECEF, shape (3, 3)."""
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-so, -sl * co, cl * co],
            [co, -sl * so, cl * so],
            [0.0, cl, sl],
        ]
    )
