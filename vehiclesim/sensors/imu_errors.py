"""The virtual IMU's error model: per-seed constants and white noise on the true
increments.

Per-seed constants from the caller's Generator (:class:`ImuErrors`): measured ``dtheta =
M_g dtheta_true + b_g dt + N_g sqrt(dt) n``, likewise for dv with ``M_a``, ``b_a`` and the
velocity random walk; ``M = I + diag(scale factor) + misalignment`` (six independent small
off-diagonal angles: non-orthogonal axes). One compiled kernel applies it
(:func:`measure_f`), per sample in a live run and over a block in a replay
(:func:`measure_block_f`), so both give the same numbers bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from align.units import DEG, G0
from compiled import jit
from vehiclesim.scenario import Imu as ImuConfig

# M_g (3, 3), b_g (3,) rad/s, gyro ARW rad/sqrt(s), M_a (3, 3), b_a (3,) m/s^2, VRW m/s/sqrt(s)
ErrorModel = tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, float]


@dataclass(frozen=True)
class ImuErrors:
    """The TRUE error parameters of one IMU (for evaluation; never given to the filter).

    gyro_bias_b        (3,) rad/s        constant drift
    accel_bias_b       (3,) m/s^2        constant bias
    gyro_arw           rad/sqrt(s)       angle random walk (root PSD of the rate noise)
    accel_vrw          m/s/sqrt(s)       velocity random walk
    gyro_scale_factor  (3,) -            per axis, M_g diagonal minus one
    accel_scale_factor (3,) -
    gyro_misalignment  (3, 3) rad        off-diagonal part of M_g (zero diagonal)
    accel_misalignment (3, 3) rad
    """

    gyro_bias_b: np.ndarray
    accel_bias_b: np.ndarray
    gyro_arw: float
    accel_vrw: float
    gyro_scale_factor: np.ndarray
    accel_scale_factor: np.ndarray
    gyro_misalignment: np.ndarray
    accel_misalignment: np.ndarray

    @property
    def gyro_matrix(self) -> np.ndarray:
        return np.eye(3) + np.diag(self.gyro_scale_factor) + self.gyro_misalignment

    @property
    def accel_matrix(self) -> np.ndarray:
        return np.eye(3) + np.diag(self.accel_scale_factor) + self.accel_misalignment

    @property
    def model(self) -> ErrorModel:
        """The constants :func:`measure_f` takes: M_g, b_g, gyro ARW, M_a, b_a, VRW."""
        return (
            self.gyro_matrix,
            np.array(self.gyro_bias_b, dtype=float),
            float(self.gyro_arw),
            self.accel_matrix,
            np.array(self.accel_bias_b, dtype=float),
            float(self.accel_vrw),
        )

    @property
    def is_ideal(self) -> bool:
        return not (
            self.gyro_arw
            or self.accel_vrw
            or np.any(self.gyro_bias_b)
            or np.any(self.accel_bias_b)
            or np.any(self.gyro_scale_factor)
            or np.any(self.accel_scale_factor)
            or np.any(self.gyro_misalignment)
            or np.any(self.accel_misalignment)
        )

    @classmethod
    def ideal(cls) -> ImuErrors:
        z = np.zeros(3)
        return cls(z, z, 0.0, 0.0, z, z, np.zeros((3, 3)), np.zeros((3, 3)))

    @classmethod
    def draw(cls, cfg: ImuConfig, rng: np.random.Generator) -> ImuErrors:
        """Draw the per-run constants from the scenario's sigmas (order fixed: gyro
        bias, accel bias, gyro and accel scale factors, gyro and accel misalignment)."""
        gb = rng.normal(0.0, cfg.gyro_bias_sigma_deg_per_h * DEG / 3600.0, 3)
        ab = rng.normal(0.0, cfg.accel_bias_sigma_g * G0, 3)
        gs = rng.normal(0.0, cfg.gyro_scale_factor_sigma_ppm * 1e-6, 3)
        as_ = rng.normal(0.0, cfg.accel_scale_factor_sigma_ppm * 1e-6, 3)
        sig_m = cfg.axis_misalignment_sigma_arcsec * DEG / 3600.0
        off = ~np.eye(3, dtype=bool)
        gm = np.zeros((3, 3))
        gm[off] = rng.normal(0.0, sig_m, 6)
        am = np.zeros((3, 3))
        am[off] = rng.normal(0.0, sig_m, 6)
        return cls(
            gb,
            ab,
            cfg.gyro_arw_deg_per_sqrt_h * DEG / 60.0,
            cfg.accel_vrw_g_per_sqrt_hz * G0,
            gs,
            as_,
            gm,
            am,
        )


class NormalStream:
    """Standard normal draws of a fixed width from a Generator, in blocks (one RNG call
    per ``block`` samples keeps the per-sample path cheap). ``next()`` and ``take(n)``
    consume the same stream, so a batch equals the per-sample sequence bit for bit."""

    def __init__(self, rng: np.random.Generator, width: int, block: int = 4096) -> None:
        self._rng = rng
        self._width = width
        self._block = block
        self._buf = np.empty((0, width))
        self._i = 0

    def next(self) -> np.ndarray:
        """(width,) the next draws (a view of the block: read, never write)."""
        if self._i == self._buf.shape[0]:
            self._refill()
        row = self._buf[self._i]
        self._i += 1
        return row

    def take(self, n: int) -> np.ndarray:
        """(n, width) the next ``n`` rows of draws."""
        out = np.empty((n, self._width))
        k = 0
        while k < n:
            if self._i == self._buf.shape[0]:
                self._refill()
            m = min(n - k, self._buf.shape[0] - self._i)
            out[k : k + m] = self._buf[self._i : self._i + m]
            self._i += m
            k += m
        return out

    def _refill(self) -> None:
        self._buf = self._rng.standard_normal((self._block, self._width))
        self._i = 0


@jit
def measure_f(
    out: np.ndarray, true: np.ndarray, dt: float, normals: np.ndarray, model: ErrorModel
) -> None:
    """The error model on one interval of dt (s) (compiled kernel): ``out[:6]`` the
    measured (dtheta_b rad, dv_b m/s) of the true increments ``true[:6]`` with the
    standard normals ``normals[:6]``; ``model`` :attr:`ImuErrors.model`."""
    Mg, bg, arw, Ma, ba, vrw = model
    sq = math.sqrt(dt)
    sg, sa = arw * sq, vrw * sq
    for r in range(3):
        out[r] = (
            Mg[r, 0] * true[0] + Mg[r, 1] * true[1] + Mg[r, 2] * true[2] + bg[r] * dt
        ) + sg * normals[r]
        out[3 + r] = (
            Ma[r, 0] * true[3] + Ma[r, 1] * true[4] + Ma[r, 2] * true[5] + ba[r] * dt
        ) + sa * normals[3 + r]


@jit
def measure_block_f(
    true: np.ndarray, dt: np.ndarray, normals: np.ndarray, model: ErrorModel
) -> np.ndarray:
    """:func:`measure_f` on every row: true (k, 6), dt (k,), normals (k, 6) -> (k, 6)."""
    out = np.empty_like(true)
    for j in range(true.shape[0]):
        measure_f(out[j], true[j], dt[j], normals[j], model)
    return out


def apply_imu_errors(
    dtheta: np.ndarray, dv: np.ndarray, dt: float, errors: ImuErrors, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Batch form of the error model: rows of true increments (k, 3) over intervals dt
    (s), standard normals (k, 6) -> measured increments (what :class:`VirtualImu`
    applies per sample)."""
    out = measure_block_f(
        np.concatenate((dtheta, dv), axis=1),
        np.full(dtheta.shape[0], float(dt)),
        np.ascontiguousarray(normals, dtype=float),
        errors.model,
    )
    return out[:, :3], out[:, 3:]
