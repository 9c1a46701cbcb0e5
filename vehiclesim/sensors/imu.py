"""Virtual strapdown IMU: inverse strapdown of the IMU-point truth, plus its errors.

Inverse strapdown (DESIGN.md section 3), per physics step (t0, t1] of length dt:

- Between the truth samples the attitude turns at a constant rate relative to n (as
  PyBullet integrates): ``C_b_n(t0 + tau) = C_b_n0 exp([theta tau/dt x])`` with
  ``theta = rotvec(C_b_n0^T C_b_n1)``; the velocity of the IMU point is linear.
- Gyros: ``omega_ib_b = omega_nb_b + C_n_b (omega_ie_n + omega_en_n)``. Integrated over
  the step with omega_in_n at mid-step, ``z = C_n_b0 omega_in_n dt``:
  ``dtheta = theta + (I - [theta x]/2) z = theta + z + z x theta / 2`` (terms of order
  |z|^2 ~ 1e-14 rad dropped).
- Accelerometers: ``f_n = dv_n/dt + (2 omega_ie_n + omega_en_n) x v_n - g_n`` with the
  step's mean acceleration, Coriolis at the mid-step velocity and normal gravity at the
  mid-step position (exact for the linear velocity up to the change of the Earth terms
  over one step); in b: ``dv = int_0^dt exp(-[theta tau/dt x]) dtau C_n_b0 f_n
  = (I - [theta x]/2 + [theta x]^2/6) C_n_b0 f_n dt``.
- The increments of an IMU interval are the sums of those of its physics steps: the
  true integrals of the body-frame rate and specific force.

With these, the project's SINS (align.strapdown, two-sample coning and sculling)
reproduces the truth; tests/test_imu_roundtrip.py measures how well.

Error model (per-seed constants from the caller's Generator, :class:`ImuErrors`):
measured ``dtheta = M_g dtheta_true + b_g dt + N_g sqrt(dt) n``, likewise for dv with
``M_a``, ``b_a`` and the velocity random walk; ``M = I + diag(scale factor) +
misalignment`` (six independent small off-diagonal angles: non-orthogonal axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# the navigator's own Earth model: one formula for the IMU and the SINS
from align.earth import gravity_f as _gravity_f
from align.earth import omega_in_f as _omega_in
from align.messages import ImuSample
from align.units import DEG, G0
from compiled import jit
from vehiclesim.scenario import Imu as ImuConfig
from vehiclesim.truth.truth_log import TruthColumns
from vehiclesim.truth.truth_row import TruthRow

Vec3 = tuple[float, float, float]


@jit
def inverse_strapdown_f(
    C0: np.ndarray,
    C1: np.ndarray,
    v0: np.ndarray,
    v1: np.ndarray,
    lat0: float,
    lat1: float,
    h0: float,
    h1: float,
    dt: float,
) -> tuple[Vec3, Vec3]:
    """True gyro and accelerometer increments over one physics step (compiled kernel).

    C0, C1 : (3, 3) C_b_n at the ends of the step
    v0, v1 : (3,) ENU velocity of the IMU point, m/s; lat rad, h m; dt s
    Returns ``(dtheta_b, dv_b)`` in rad and m/s (see the module docstring).
    """
    a00, a01, a02 = C0[0, 0], C0[0, 1], C0[0, 2]
    a10, a11, a12 = C0[1, 0], C0[1, 1], C0[1, 2]
    a20, a21, a22 = C0[2, 0], C0[2, 1], C0[2, 2]
    b00, b01, b02 = C1[0, 0], C1[0, 1], C1[0, 2]
    b10, b11, b12 = C1[1, 0], C1[1, 1], C1[1, 2]
    b20, b21, b22 = C1[2, 0], C1[2, 1], C1[2, 2]
    # R = C0^T C1; only its trace and antisymmetric part are needed
    r01 = a00 * b01 + a10 * b11 + a20 * b21
    r10 = a01 * b00 + a11 * b10 + a21 * b20
    r02 = a00 * b02 + a10 * b12 + a20 * b22
    r20 = a02 * b00 + a12 * b10 + a22 * b20
    r12 = a01 * b02 + a11 * b12 + a21 * b22
    r21 = a02 * b01 + a12 * b11 + a22 * b21
    tr = (
        a00 * b00
        + a10 * b10
        + a20 * b20
        + a01 * b01
        + a11 * b11
        + a21 * b21
        + a02 * b02
        + a12 * b12
        + a22 * b22
    )
    wx, wy, wz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    s = math.sqrt(wx * wx + wy * wy + wz * wz)
    k = math.atan2(s, 0.5 * (tr - 1.0)) / s if s > 1e-300 else 1.0
    tx, ty, tz = k * wx, k * wy, k * wz

    lat = 0.5 * (lat0 + lat1)
    h = 0.5 * (h0 + h1)
    ve = 0.5 * (v0[0] + v1[0])
    vn = 0.5 * (v0[1] + v1[1])
    vu = 0.5 * (v0[2] + v1[2])
    wie_n, wie_u, wen_e, wen_n, wen_u, _, _, _ = _omega_in(lat, h, ve, vn)

    # z = C_n_b0 omega_in_n dt
    ie, in_, iu = wen_e * dt, (wie_n + wen_n) * dt, (wie_u + wen_u) * dt
    zx = a00 * ie + a10 * in_ + a20 * iu
    zy = a01 * ie + a11 * in_ + a21 * iu
    zz = a02 * ie + a12 * in_ + a22 * iu
    dth = (
        tx + zx + 0.5 * (zy * tz - zz * ty),
        ty + zy + 0.5 * (zz * tx - zx * tz),
        tz + zz + 0.5 * (zx * ty - zy * tx),
    )

    # specific force in n: mean acceleration + Coriolis/transport - gravity
    cx, cy, cz = wen_e, 2.0 * wie_n + wen_n, 2.0 * wie_u + wen_u
    g = _gravity_f(lat, h)
    fe = (v1[0] - v0[0]) + (cy * vu - cz * vn) * dt
    fn = (v1[1] - v0[1]) + (cz * ve - cx * vu) * dt
    fu = (v1[2] - v0[2]) + (cx * vn - cy * ve + g) * dt
    ux = a00 * fe + a10 * fn + a20 * fu
    uy = a01 * fe + a11 * fn + a21 * fu
    uz = a02 * fe + a12 * fn + a22 * fu
    px, py, pz = ty * uz - tz * uy, tz * ux - tx * uz, tx * uy - ty * ux  # theta x u
    qx, qy, qz = ty * pz - tz * py, tz * px - tx * pz, tx * py - ty * px  # theta x (theta x u)
    c6 = 1.0 / 6.0
    dv = (ux - 0.5 * px + c6 * qx, uy - 0.5 * py + c6 * qy, uz - 0.5 * pz + c6 * qz)
    return dth, dv


def inverse_strapdown_step_f(
    C0: list[list[float]],
    C1: list[list[float]],
    v0: Vec3,
    v1: Vec3,
    lat0: float,
    lat1: float,
    h0: float,
    h1: float,
    dt: float,
) -> tuple[Vec3, Vec3]:
    """:func:`inverse_strapdown_f` of nested lists (row-major C_b_n) and velocity tuples."""
    return inverse_strapdown_f(
        np.asarray(C0, dtype=float),
        np.asarray(C1, dtype=float),
        np.asarray(v0, dtype=float),
        np.asarray(v1, dtype=float),
        lat0,
        lat1,
        h0,
        h1,
        dt,
    )


def inverse_strapdown_step(
    C_b_n0: np.ndarray,
    C_b_n1: np.ndarray,
    v0_n: np.ndarray,
    v1_n: np.ndarray,
    lat0: float,
    lat1: float,
    h0: float,
    h1: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """numpy form of :func:`inverse_strapdown_f`: ``(dtheta_b (3,), dv_b (3,))``."""
    dth, dv = inverse_strapdown_f(
        np.asarray(C_b_n0, dtype=float),
        np.asarray(C_b_n1, dtype=float),
        np.asarray(v0_n, dtype=float),
        np.asarray(v1_n, dtype=float),
        lat0,
        lat1,
        h0,
        h1,
        dt,
    )
    return np.array(dth), np.array(dv)


@jit
def imu_step_f(
    state: np.ndarray,
    C0: np.ndarray,
    C1: np.ndarray,
    v0: np.ndarray,
    v1: np.ndarray,
    lat0: float,
    lat1: float,
    h0: float,
    h1: float,
    dt: float,
) -> None:
    """Add one physics step's true increments to ``state[:6]`` (dtheta_b, dv_b) and count
    it in ``state[6]`` (compiled kernel; :class:`VirtualImu`)."""
    dth, dv = inverse_strapdown_f(C0, C1, v0, v1, lat0, lat1, h0, h1, dt)
    for i in range(3):
        state[i] += dth[i]
        state[3 + i] += dv[i]
    state[6] += 1.0


@jit
def interval_increments_f(
    t: np.ndarray,
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    lat: np.ndarray,
    h: np.ndarray,
    decimation: int,
    state: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`imu_step_f` over consecutive physics steps at once (compiled kernel): the
    true increments of every IMU interval that ends within the rows, as the per-step
    accumulation gives them, bit for bit.

    t (n,) s; C_b_n (n, 3, 3); v_n (n, 3) m/s; lat (n,) rad; h (n,) m: the IMU-point
    truth, row 0 the start of the first step; ``state`` (7,) the accumulator of
    :func:`imu_step_f`, left holding the unfinished interval. Returns the row index at
    which each interval ends (k,) and its increments (k, 6): dtheta_b rad, dv_b m/s.
    """
    n = t.shape[0]
    ends = np.empty(max(0, n - 1) // decimation + 1, dtype=np.int64)
    out = np.empty((ends.shape[0], 6))
    k = 0
    for i in range(1, n):
        imu_step_f(
            state,
            C_b_n[i - 1],
            C_b_n[i],
            v_n[i - 1],
            v_n[i],
            lat[i - 1],
            lat[i],
            h[i - 1],
            h[i],
            t[i] - t[i - 1],
        )
        if state[6] >= decimation:
            ends[k] = i
            for j in range(6):
                out[k, j] = state[j]
                state[j] = 0.0
            state[6] = 0.0
            k += 1
    return ends[:k], out[:k]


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
    out: np.ndarray,
    true: np.ndarray,
    dt: float,
    normals: np.ndarray,
    Mg: np.ndarray,
    bg: np.ndarray,
    arw: float,
    Ma: np.ndarray,
    ba: np.ndarray,
    vrw: float,
) -> None:
    """The error model on one interval of dt (s) (compiled kernel): ``out[:6]`` the
    measured (dtheta_b rad, dv_b m/s) of the true increments ``true[:6]`` with the
    standard normals ``normals[:6]``; M (3, 3) scale factor and misalignment, b (3,)
    bias per s, arw and vrw the white noise per sqrt(s) (see the module docstring)."""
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
    true: np.ndarray,
    dt: np.ndarray,
    normals: np.ndarray,
    Mg: np.ndarray,
    bg: np.ndarray,
    arw: float,
    Ma: np.ndarray,
    ba: np.ndarray,
    vrw: float,
) -> np.ndarray:
    """:func:`measure_f` on every row: true (k, 6), dt (k,), normals (k, 6) -> (k, 6)."""
    out = np.empty_like(true)
    for j in range(true.shape[0]):
        measure_f(out[j], true[j], dt[j], normals[j], Mg, bg, arw, Ma, ba, vrw)
    return out


def apply_imu_errors(
    dtheta: np.ndarray, dv: np.ndarray, dt: float, errors: ImuErrors, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Batch form of the error model: rows of true increments (k, 3) over intervals dt
    (s), standard normals (k, 6) -> measured increments (what :class:`VirtualImu`
    applies per sample)."""
    e = errors
    out = measure_block_f(
        np.concatenate((dtheta, dv), axis=1),
        np.full(dtheta.shape[0], float(dt)),
        np.ascontiguousarray(normals, dtype=float),
        e.gyro_matrix,
        e.gyro_bias_b,
        e.gyro_arw,
        e.accel_matrix,
        e.accel_bias_b,
        e.accel_vrw,
    )
    return out[:, :3], out[:, 3:]


class VirtualImu:
    """The IMU: feed every physics step's :class:`TruthRow`, get an
    :class:`~align.messages.ImuSample` every ``physics_rate_hz / rate_hz`` steps.

    ``errors`` holds the true error constants; ``last_true`` the error-free increments
    of the last emitted sample (for evaluation).
    """

    def __init__(
        self,
        cfg: ImuConfig,
        physics_rate_hz: int,
        rng: np.random.Generator,
        ideal: bool = False,
    ) -> None:
        if physics_rate_hz % cfg.rate_hz:
            raise ValueError("IMU rate must divide the physics rate")
        self.decimation = physics_rate_hz // cfg.rate_hz
        self.errors = ImuErrors.ideal() if ideal else ImuErrors.draw(cfg, rng)
        self._ideal = self.errors.is_ideal
        e = self.errors
        self._model = (  # measure_f's error constants
            e.gyro_matrix,
            np.array(e.gyro_bias_b, dtype=float),
            float(e.gyro_arw),
            e.accel_matrix,
            np.array(e.accel_bias_b, dtype=float),
            float(e.accel_vrw),
        )
        self._noise = NormalStream(rng, 6)
        self._prev: TruthRow | None = None
        self._t_last = 0.0
        self._acc = np.zeros(7)  # dtheta_b, dv_b summed over the interval, steps in it
        self.last_true: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, row: TruthRow) -> ImuSample | None:
        """Take the truth of one physics step; return a sample at the end of an IMU
        interval, else None."""
        prev = self._prev
        self._prev = row
        if prev is None:
            self._t_last = row.t
            return None
        acc = self._acc
        imu_step_f(
            acc,
            prev.C_b_n,
            row.C_b_n,
            prev.imu_v_n,
            row.imu_v_n,
            prev.imu_lat,
            row.imu_lat,
            prev.imu_h,
            row.imu_h,
            row.t - prev.t,
        )
        if acc[6] < self.decimation:
            return None
        dt = row.t - self._t_last
        self._t_last = row.t
        self.last_true = (acc[:3].copy(), acc[3:6].copy())
        out = acc[:6].copy()
        if not self._ideal:
            measure_f(out, acc, dt, self._noise.next(), *self._model)
        acc[:] = 0.0
        return ImuSample(row.t, out[:3], out[3:])

    def block(self, truth: TruthColumns) -> tuple[np.ndarray, list[ImuSample]]:
        """What :meth:`step` returns over all the rows of ``truth`` (consecutive physics
        steps, a fresh IMU: row 0 starts its first interval), computed at once: the row
        index of each sample and the samples, equal to stepping bit for bit. The IMU is
        left as stepping would leave it (on the last row, mid-interval)."""
        if self._prev is not None:
            raise ValueError("block() starts a fresh IMU: this one has been stepped")
        if len(truth) == 0:
            return np.empty(0, dtype=np.int64), []
        t, lat, h = (truth.scalars[:, i] for i in (0, 4, 6))
        ends, true = interval_increments_f(
            t, truth.C_b_n, truth.imu_v_n, lat, h, self.decimation, self._acc
        )
        times = t[ends]
        self._t_last = float(times[-1]) if len(ends) else float(t[0])
        self._prev = next(truth.rows(slice(len(truth) - 1, None)))
        if len(ends) == 0:
            return ends, []
        self.last_true = (true[-1, :3].copy(), true[-1, 3:].copy())
        if not self._ideal:
            dt = np.diff(times, prepend=t[0])
            true = measure_block_f(true, dt, self._noise.take(len(ends)), *self._model)
        samples = [ImuSample(ti, x[:3], x[3:]) for ti, x in zip(times.tolist(), true, strict=True)]
        return ends, samples
