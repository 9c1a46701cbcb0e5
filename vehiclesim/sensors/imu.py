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

The measured increments are the true ones through the error model of
:mod:`vehiclesim.sensors.imu_errors`.
"""

from __future__ import annotations

import math

import numpy as np

# the navigator's own Earth model: one formula for the IMU and the SINS
from align.earth import gravity_f as _gravity_f
from align.earth import omega_in_f as _omega_in
from align.messages import ImuSample
from compiled import jit
from vehiclesim.scenario import Imu as ImuConfig
from vehiclesim.sensors.imu_errors import ImuErrors, NormalStream, measure_block_f, measure_f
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
        self._model = self.errors.model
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
            measure_f(out, acc, dt, self._noise.next(), self._model)
        acc[:] = 0.0
        return ImuSample(row.t, out[:3], out[3:])

    def block(self, truth: TruthColumns) -> tuple[np.ndarray, list[ImuSample]]:
        """What :meth:`step` returns over all the rows of ``truth`` (consecutive physics
        steps, the next ones: a fresh IMU's first row starts its first interval, a
        stepped one's interval goes on from its last row), computed at once: the row
        index of each sample and the samples, equal to stepping bit for bit. The IMU is
        left as stepping would leave it (on the last row, mid-interval)."""
        ends, increments = self.block_increments(truth)
        times = truth.scalars[ends, 0].tolist()
        return ends, list(map(ImuSample, times, increments[:, :3], increments[:, 3:]))

    def block_increments(self, truth: TruthColumns) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`block` as arrays: the row index of each sample (k,) (its time is that
        row's) and its increments (k, 6), ``dtheta_b`` rad then ``dv_b`` m/s."""
        if len(truth) == 0:
            return np.empty(0, dtype=np.int64), np.empty((0, 6))
        t, lat, h = (truth.scalars[:, i] for i in (0, 4, 6))
        C_b_n, v_n = truth.C_b_n, truth.imu_v_n
        prev = self._prev
        if prev is None:
            t_last = float(t[0])
        else:  # the previous row starts the first step
            t_last = self._t_last
            t, lat, h = np.r_[prev.t, t], np.r_[prev.imu_lat, lat], np.r_[prev.imu_h, h]
            C_b_n = np.concatenate((prev.C_b_n[np.newaxis], C_b_n))
            v_n = np.concatenate((prev.imu_v_n[np.newaxis], v_n))
        ends, true = interval_increments_f(t, C_b_n, v_n, lat, h, self.decimation, self._acc)
        times = t[ends]
        if prev is not None:
            ends = ends - 1
        self._t_last = float(times[-1]) if len(ends) else t_last
        self._prev = truth.row(len(truth) - 1)
        if len(ends) == 0:
            return ends, np.empty((0, 6))
        self.last_true = (true[-1, :3].copy(), true[-1, 3:].copy())
        if not self._ideal:
            dt = np.diff(times, prepend=t_last)
            true = measure_block_f(true, dt, self._noise.take(len(ends)), self._model)
        return ends, true
