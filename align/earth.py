"""WGS-84 Earth model: radii, normal gravity, Earth rate, transport rate.

All functions are pure, take SI units and radians, and resolve vectors in the local
ENU frame n (see the package docstring).

One implementation of each formula: the scalar kernels ``*_f`` (plain floats, compiled
by :func:`compiled.jit`) are what the per-sample navigation, the filter model, the
virtual IMU and the truth builder call; the numpy functions below wrap them (their
results are the kernels' to the last bit).
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit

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


# --- scalar kernels ------------------------------------------------------------------


@jit
def radii_f(lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature ``(R_M, R_N)`` in m."""
    s = math.sin(lat)
    w2 = 1.0 - E2 * s * s
    rn = A / math.sqrt(w2)
    return rn * (1.0 - E2) / w2, rn


@jit
def radius_slopes_f(lat: float) -> tuple[float, float]:
    """``(dR_M/dlat, dR_N/dlat)``, m/rad."""
    R_M, R_N = radii_f(lat)
    s, c = math.sin(lat), math.cos(lat)
    w2 = 1.0 - E2 * s * s
    return 3.0 * R_M * E2 * s * c / w2, R_N * E2 * s * c / w2


@jit
def gravity_f(lat: float, h: float) -> float:
    """Magnitude of normal gravity at geodetic latitude ``lat`` and height ``h``, m/s^2.

    Somigliana's closed formula on the ellipsoid, with the second-order free-air term
    of NIMA TR8350.2 (eq. 4-3) for the height.
    """
    s2 = math.sin(lat) ** 2
    g0 = G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 * h * h / (A * A))


@jit
def omega_in_f(
    lat: float, h: float, ve: float, vn: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """Earth rate and transport rate in ENU at (lat, h, v), plus the radii and cos(lat).

    Returns ``(wie_n, wie_u, wen_e, wen_n, wen_u, R_M + h, R_N + h, cos(lat))``;
    ``wie_e`` is zero.
    """
    s = math.sin(lat)
    c = math.cos(lat)
    rm, rn = radii_f(lat)
    rmh = rm + h
    rnh = rn + h
    return (
        OMEGA_IE * c,
        OMEGA_IE * s,
        -vn / rmh,
        ve / rnh,
        ve * s / (c * rnh),
        rmh,
        rnh,
        c,
    )


# --- numpy API -----------------------------------------------------------------------


def radii(lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature ``(R_M, R_N)`` in m (:func:`radii_f`)."""
    return radii_f(float(lat))


def gravity(lat: float, h: float) -> float:
    """Magnitude of normal gravity, m/s^2 (:func:`gravity_f`)."""
    return gravity_f(float(lat), float(h))


def gravity_n(lat: float, h: float) -> np.ndarray:
    """Normal gravity vector ``g_n = [0, 0, -g]``, shape (3,), m/s^2, ENU."""
    return np.array([0.0, 0.0, -gravity(lat, h)])


def omega_ie_n(lat: float) -> np.ndarray:
    """Earth rate resolved in ENU, shape (3,), rad/s (:func:`omega_in_f`)."""
    wie_n, wie_u, _, _, _, _, _, _ = omega_in_f(float(lat), 0.0, 0.0, 0.0)
    return np.array([0.0, wie_n, wie_u])


def omega_en_n(lat: float, h: float, v_n: np.ndarray) -> np.ndarray:
    """Transport rate of ENU over the ellipsoid, shape (3,), rad/s (:func:`omega_in_f`)."""
    _, _, wen_e, wen_n, wen_u, _, _, _ = omega_in_f(
        float(lat), float(h), float(v_n[0]), float(v_n[1])
    )
    return np.array([wen_e, wen_n, wen_u])


def geodetic_rates(lat: float, h: float, v_n: np.ndarray) -> np.ndarray:
    """``[dlat/dt, dlon/dt, dh/dt]`` from the ENU velocity (curvilinear equations)."""
    R_M, R_N = radii(lat)
    return np.array([v_n[1] / (R_M + h), v_n[0] / ((R_N + h) * np.cos(lat)), v_n[2]])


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
