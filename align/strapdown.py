"""Strapdown INS mechanization on IMU increments, ENU local-level frame, WGS-84.

One IMU interval (t - dt, t] is processed by :func:`sins_update` in the classic
two-speed form (Savage, "Strapdown Analytics"; Yan Gongmin's PSINS):

attitude
    ``C_b_n(k) = exp(-[zeta x]) C_b_n(k-1) exp([phi x])`` with the body rotation vector
    ``phi = dtheta + 1/12 dtheta_prev x dtheta`` (two-sample coning correction) and the
    n-frame rotation ``zeta = omega_in_n dt``, ``omega_in_n = omega_ie_n + omega_en_n``
    evaluated at mid-interval.
velocity
    ``dv_sf_b = dv + 1/2 dtheta x dv + 1/12 (dtheta_prev x dv + dv_prev x dtheta)``
    (rotation compensation + sculling), projected with the start attitude and half the
    n-frame rotation, ``dv_sf_n = (I - 1/2 [zeta x]) C_b_n(k-1) dv_sf_b``; then
    ``v(k) = v(k-1) + dv_sf_n + (g_n - (2 omega_ie_n + omega_en_n) x v_mid) dt`` with
    Coriolis and normal gravity at the mid-interval (extrapolated) position and velocity.
position
    curvilinear equations on the ellipsoid, trapezoidal in velocity, radii at
    mid-interval.

The two-sample corrections assume equal consecutive intervals; the first interval
after start (no previous increments) uses zeros, i.e. a one-sample algorithm.

Error-state sign convention (the filter relies on it, see :meth:`Strapdown.correct`):

- attitude: ``C_b_n_computed = (I - [phi x]) C_b_n_true``, so
  ``C_b_n_true = exp([phi x]) C_b_n_computed``;
- velocity: ``dv_n = v_n_computed - v_n_true``;
- position: ``dlat = lat_computed - lat_true`` (likewise ``dlon``, ``dh``).

The per-sample maths is plain Python floats (numpy call overhead on 3-vectors would
dominate); the public functions take and return numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from align.earth import gravity_f, omega_in_f, radii_f
from align.messages import ImuSample
from align.rotations import Mat9, exp_skew_f, mat9, mul_f
from compiled import fields, jit, new_record, record_view


@dataclass(frozen=True, slots=True)
class NavState:
    """SINS navigation state at time ``t``.

    t     : s
    C_b_n : ndarray (3, 3), IMU frame b to ENU
    v_n   : ndarray (3,), m/s, ENU velocity of the IMU point over the Earth
    lat, lon : rad, geodetic, of the IMU point
    h     : m, height above the ellipsoid
    """

    t: float
    C_b_n: np.ndarray
    v_n: np.ndarray
    lat: float
    lon: float
    h: float


# ---------------------------------------------------------------------------------
# float kernels (no numpy in the per-sample path; compiled by numba, see :mod:`compiled`)


@jit
def _attitude_f(
    C: Mat9,
    ax: float,
    ay: float,
    az: float,
    px: float,
    py: float,
    pz: float,
    zx: float,
    zy: float,
    zz: float,
) -> Mat9:
    """``exp(-[zeta x]) C exp([phi x])``, phi = dtheta + 1/12 dtheta_prev x dtheta."""
    k = 1.0 / 12.0
    rx = ax + k * (py * az - pz * ay)
    ry = ay + k * (pz * ax - px * az)
    rz = az + k * (px * ay - py * ax)
    return mul_f(exp_skew_f(-zx, -zy, -zz), mul_f(C, exp_skew_f(rx, ry, rz)))


@jit
def _sins_f(
    C: Mat9,
    ve: float,
    vn: float,
    vu: float,
    lat: float,
    lon: float,
    h: float,
    a: tuple[float, float, float],
    u: tuple[float, float, float],
    ap: tuple[float, float, float],
    up: tuple[float, float, float],
    dt: float,
) -> tuple[Mat9, float, float, float, float, float, float]:
    """One mechanization interval on floats; see the module docstring."""
    ax, ay, az = a
    ux, uy, uz = u
    px, py, pz = ap
    qx, qy, qz = up
    # specific-force velocity increment in b(k-1): rotation + sculling compensation
    k = 1.0 / 12.0
    bx = ux + 0.5 * (ay * uz - az * uy) + k * (py * uz - pz * uy + qy * az - qz * ay)
    by = uy + 0.5 * (az * ux - ax * uz) + k * (pz * ux - px * uz + qz * ax - qx * az)
    bz = uz + 0.5 * (ax * uy - ay * ux) + k * (px * uy - py * ux + qx * ay - qy * ax)
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    fe = c0 * bx + c1 * by + c2 * bz
    fn = c3 * bx + c4 * by + c5 * bz
    fu = c6 * bx + c7 * by + c8 * bz

    # mid-interval position from the start velocity (its error is O(accel dt^2), ~1e-5 m)
    rm0, _ = radii_f(lat)
    hd = 0.5 * dt
    lat_m = lat + hd * vn / (rm0 + h)
    h_m = h + hd * vu
    g = gravity_f(lat_m, h_m)
    # mid-interval velocity predicted from this increment; Coriolis and the n-frame
    # rotation change it by ~omega v dt, far below what it feeds (transport rate)
    ve_m = ve + 0.5 * fe
    vn_m = vn + 0.5 * fn
    vu_m = vu + 0.5 * (fu - g * dt)
    wie_n, wie_u, wen_e, wen_n, wen_u, rmh, rnh, cl = omega_in_f(lat_m, h_m, ve_m, vn_m)

    # omega_in_n dt; half of it rotates the projected increment to mid-interval
    zx = wen_e * dt
    zy = (wie_n + wen_n) * dt
    zz = (wie_u + wen_u) * dt
    dfe = fe - 0.5 * (zy * fu - zz * fn)
    dfn = fn - 0.5 * (zz * fe - zx * fu)
    dfu = fu - 0.5 * (zx * fn - zy * fe)
    # Coriolis (2 omega_ie + omega_en) x v_mid
    wx = wen_e
    wy = 2.0 * wie_n + wen_n
    wz = 2.0 * wie_u + wen_u
    cor_e = wy * vu_m - wz * vn_m
    cor_n = wz * ve_m - wx * vu_m
    cor_u = wx * vn_m - wy * ve_m
    ve1 = ve + dfe - cor_e * dt
    vn1 = vn + dfn - cor_n * dt
    vu1 = vu + dfu - (cor_u + g) * dt

    lat1 = lat + hd * (vn + vn1) / rmh
    lon1 = lon + hd * (ve + ve1) / (rnh * cl)
    h1 = h + hd * (vu + vu1)

    C1 = _attitude_f(C, ax, ay, az, px, py, pz, zx, zy, zz)
    return C1, ve1, vn1, vu1, lat1, lon1, h1


@jit
def _reorthonormalize(C: Mat9) -> Mat9:
    """One Bjorck step ``1.5 C - 0.5 C C^T C`` towards the nearest rotation.

    Repeated products drift from orthonormality by ~1e-16 per step, systematically:
    ~1e-10 after an hour at 200 Hz, which scales the specific force and feeds the
    unstable vertical channel. The shells call this every ``_REORTHO_EVERY`` steps.
    """
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    # S = C C^T (symmetric), result = (1.5 I - 0.5 S) C
    s00 = c0 * c0 + c1 * c1 + c2 * c2
    s11 = c3 * c3 + c4 * c4 + c5 * c5
    s22 = c6 * c6 + c7 * c7 + c8 * c8
    s01 = c0 * c3 + c1 * c4 + c2 * c5
    s02 = c0 * c6 + c1 * c7 + c2 * c8
    s12 = c3 * c6 + c4 * c7 + c5 * c8
    return mul_f(
        (
            1.5 - 0.5 * s00,
            -0.5 * s01,
            -0.5 * s02,
            -0.5 * s01,
            1.5 - 0.5 * s11,
            -0.5 * s12,
            -0.5 * s02,
            -0.5 * s12,
            1.5 - 0.5 * s22,
        ),
        C,
    )


_REORTHO_EVERY = 256  # steps


@dataclass(frozen=True)
class SinsRecord:
    """Fields of the Strapdown state record (float64; :func:`compiled.record_dtype`):
    attitude ``C`` = C_b_n row-major, velocity ``v`` ENU, position, the previous
    increments (two-sample corrections) and the step counter ``n``."""

    C: np.ndarray = field(metadata={"shape": (9,)})
    v: np.ndarray = field(metadata={"shape": (3,)})
    lat: float
    lon: float
    h: float
    dtheta_prev: np.ndarray = field(metadata={"shape": (3,)})
    dv_prev: np.ndarray = field(metadata={"shape": (3,)})
    n: float


SINS_VIEW = record_view(SinsRecord)  # the storage as a record, inside kernels too


@jit
def _sins_step(
    state: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    ux: float,
    uy: float,
    uz: float,
    dt: float,
) -> None:
    """:func:`_sins_f` in place on the :class:`SinsRecord` storage ``state``."""
    s = state.view(SINS_VIEW)[0]
    c, v, a, u = s.C, s.v, s.dtheta_prev, s.dv_prev
    C1, ve, vn, vu, lat, lon, h = _sins_f(
        (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]),
        v[0],
        v[1],
        v[2],
        s.lat,
        s.lon,
        s.h,
        (ax, ay, az),
        (ux, uy, uz),
        (a[0], a[1], a[2]),
        (u[0], u[1], u[2]),
        dt,
    )
    n = s.n + 1.0
    if n % _REORTHO_EVERY == 0.0:
        C1 = _reorthonormalize(C1)
    for i in range(9):
        c[i] = C1[i]
    v[0], v[1], v[2] = ve, vn, vu
    s.lat, s.lon, s.h = lat, lon, h
    a[0], a[1], a[2] = ax, ay, az
    u[0], u[1], u[2] = ux, uy, uz
    s.n = n


@jit
def _sins_correct(
    state: np.ndarray,
    px: float,
    py: float,
    pz: float,
    dve: float,
    dvn: float,
    dvu: float,
    dlat: float,
    dlon: float,
    dh: float,
) -> None:
    """:meth:`Strapdown.correct` on the :class:`SinsRecord` storage ``state``."""
    s = state.view(SINS_VIEW)[0]
    c, v = s.C, s.v
    C1 = mul_f(exp_skew_f(px, py, pz), (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]))
    for i in range(9):
        c[i] = C1[i]
    v[0] -= dve
    v[1] -= dvn
    v[2] -= dvu
    s.lat -= dlat
    s.lon -= dlon
    s.h -= dh


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
    return float(x), float(y), float(z)


# ---------------------------------------------------------------------------------
# public numpy API


def attitude_update(
    C_b_n: np.ndarray,
    dtheta_b: np.ndarray,
    dtheta_prev_b: np.ndarray,
    omega_in_n: np.ndarray,
    dt: float,
) -> np.ndarray:
    """One attitude interval, shared by the SINS and the dead reckoning.

    C_b_n         : (3, 3) attitude at the start of the interval
    dtheta_b      : (3,) rad, gyro angle increment over the interval, b
    dtheta_prev_b : (3,) rad, increment over the previous interval (zeros at start)
    omega_in_n    : (3,) rad/s, rotation rate of n against inertial space, ENU,
                    preferably at mid-interval
    dt            : s
    Returns C_b_n (3, 3) at the end: ``exp(-[omega_in_n dt x]) C_b_n exp([phi x])``,
    ``phi = dtheta + 1/12 dtheta_prev x dtheta``.
    """
    ax, ay, az = _vec3(dtheta_b)
    px, py, pz = _vec3(dtheta_prev_b)
    wx, wy, wz = _vec3(omega_in_n)
    C1 = _attitude_f(mat9(C_b_n), ax, ay, az, px, py, pz, wx * dt, wy * dt, wz * dt)
    return np.array(C1).reshape(3, 3)


def sins_update(
    state: NavState,
    dtheta_b: np.ndarray,
    dv_b: np.ndarray,
    dtheta_prev_b: np.ndarray,
    dv_prev_b: np.ndarray,
    dt: float,
) -> NavState:
    """Propagate ``state`` over one IMU interval of length ``dt`` (s).

    dtheta_b, dv_b           : (3,) rad, m/s; increments over (t, t + dt], IMU frame b
    dtheta_prev_b, dv_prev_b : (3,) increments of the previous interval (zeros at start)
    Returns the state at ``t + dt``. See the module docstring for the algorithm.
    """
    C1, ve, vn, vu, lat, lon, h = _sins_f(
        mat9(state.C_b_n),
        *_vec3(state.v_n),
        state.lat,
        state.lon,
        state.h,
        _vec3(dtheta_b),
        _vec3(dv_b),
        _vec3(dtheta_prev_b),
        _vec3(dv_prev_b),
        dt,
    )
    return NavState(state.t + dt, np.array(C1).reshape(3, 3), np.array((ve, vn, vu)), lat, lon, h)


class Strapdown:
    """Stateful SINS: feed :class:`~align.messages.ImuSample` one at a time.

    The interval of each sample is ``imu.t - t_previous``; the first sample's interval
    starts at ``state.t``. The state is held in one :class:`SinsRecord` (the compiled kernel
    works on it in place) and converted to a :class:`NavState` only when asked for.

    Error-state sign convention for :meth:`correct` (that of ``align/__init__``):
    the errors are computed minus true, ``C_b_n_computed = (I - [phi_n x]) C_b_n_true``,
    ``dv_n = v_computed - v_true``, ``dlat = lat_computed - lat_true`` etc.
    """

    __slots__ = ("_cache", "_f", "_rec", "_t")

    def __init__(self, state: NavState) -> None:
        self._rec = new_record(SinsRecord)
        self._f = fields(self._rec, SinsRecord)
        self._set(state)

    def _set(self, state: NavState) -> None:
        s = self._f
        self._t = float(state.t)
        s.C[:] = np.asarray(state.C_b_n, dtype=float).ravel()
        s.v[:] = np.asarray(state.v_n, dtype=float)
        s.lat, s.lon, s.h = float(state.lat), float(state.lon), float(state.h)
        self._cache: NavState | None = state

    @property
    def record(self) -> np.ndarray:
        """The :class:`SinsRecord` storage (float64) the compiled kernels advance in
        place (a fused kernel that does so must call :meth:`advanced_to`)."""
        return self._rec

    @property
    def state(self) -> NavState:
        if self._cache is None:
            s = self._f
            self._cache = NavState(
                self._t,
                s.C.reshape(3, 3).copy(),
                s.v.copy(),
                float(s.lat),
                float(s.lon),
                float(s.h),
            )
        return self._cache

    @state.setter
    def state(self, state: NavState) -> None:
        """Replace the navigation state; the previous increments are kept."""
        self._set(state)

    @property
    def t(self) -> float:
        return self._t

    def propagate(self, t: float, dtheta_b: np.ndarray, dv_b: np.ndarray) -> None:
        """Process the increments over (self.t, t] without building a NavState."""
        ax, ay, az = _vec3(dtheta_b)
        ux, uy, uz = _vec3(dv_b)
        _sins_step(self._rec, ax, ay, az, ux, uy, uz, t - self._t)
        self._t = t
        self._cache = None

    def advanced_to(self, t: float) -> None:
        """The record was advanced in place to ``t`` by a fused kernel (the
        navigator's per-sample step): take the time, drop the cached state."""
        self._t = t
        self._cache = None

    def step(self, imu: ImuSample) -> NavState:
        """Process one IMU sample and return the state at ``imu.t``."""
        self.propagate(imu.t, imu.dtheta_b, imu.dv_b)
        return self.state

    def correct(
        self, phi_n: np.ndarray, dv_n: np.ndarray, dlat: float, dlon: float, dh: float
    ) -> None:
        """Closed-loop feedback of estimated errors (computed minus true).

        phi_n : (3,) rad, misalignment, ``C_b_n_computed = (I - [phi_n x]) C_b_n_true``;
                applied as ``C_b_n <- exp([phi_n x]) C_b_n``
        dv_n  : (3,) m/s, ENU; ``v_n <- v_n - dv_n``
        dlat, dlon : rad; dh : m; ``lat <- lat - dlat`` etc.
        """
        _sins_correct(self._rec, *_vec3(phi_n), *_vec3(dv_n), float(dlat), float(dlon), float(dh))
        self._cache = None
