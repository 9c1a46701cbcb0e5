"""Dead reckoning (DR): the SINS gyros plus the Doppler-radar speed.

The DR keeps its own attitude ``C_b_n`` (propagated with the very same gyro increments
and the same :func:`attitude_update` as the SINS) and its own position. Its velocity is
algebraic, not integrated: the radar speed along ``y_m`` becomes the velocity of the IMU
point in the vehicle frame m (lever arms, :func:`imu_velocity_m_from_speed`), is rotated
into b with the (estimated) installation matrix ``C_m_b`` and into n with the DR
attitude, and integrated on the ellipsoid (curvilinear equations, trapezoidal).

Error-state sign convention (same as :mod:`align.strapdown`): computed minus true,
``C_b_n_DR = (I - [phi_D x]) C_b_n_true``; ``dlat = lat_DR - lat_true`` etc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from align.earth import omega_in_f, radii_f
from align.messages import ImuSample
from align.rotations import exp_skew_f, mat9, mul_f
from align.strapdown import (
    _REORTHO_EVERY,
    _attitude_f,
    _reorthonormalize,
    _vec3,
    attitude_update,
)
from compiled import fields, jit, new_record, record_view

__all__ = [
    "DRState",
    "DeadReckoning",
    "DrParams",
    "DrRecord",
    "attitude_update",
    "dr_update",
    "imu_velocity_m_from_speed",
    "transport_turn_bound",
    "transport_turn_bound_f",
]


@dataclass(frozen=True, slots=True)
class DRState:
    """DR state at time ``t`` (s): attitude ``C_b_n`` (3, 3) b to ENU; geodetic ``lat``,
    ``lon`` (rad) and ``h`` (m) of the IMU point."""

    t: float
    C_b_n: np.ndarray
    lat: float
    lon: float
    h: float


@jit
def _cross(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


@jit
def _imu_velocity_m_f(
    speed: float,
    w: tuple[float, float, float],
    r_s: tuple[float, float, float],
    r_i: tuple[float, float, float],
) -> tuple[float, float, float]:
    # rigid body: v_P = v_axle + omega x r_P, with v_axle = [0, V_axle, 0]
    ws = _cross(w, r_s)
    v_axle = speed - ws[1]
    wi = _cross(w, r_i)
    return wi[0], v_axle + wi[1], wi[2]


def imu_velocity_m_from_speed(
    speed: float,
    omega_nb_m: np.ndarray,
    r_sensor_m: np.ndarray,
    r_imu_m: np.ndarray,
) -> np.ndarray:
    """Velocity of the IMU point over the ground, in the vehicle frame m, shape (3,), m/s.

    speed      : m/s, the radar reading: the ``y_m`` component of the ground velocity at
                 the radar mounting point (signed, negative when reversing)
    omega_nb_m : (3,) rad/s, angular rate of the vehicle against the local level, in m
                 (the Earth and transport rates are irrelevant at these lever arms)
    r_sensor_m, r_imu_m : (3,) m, radar and IMU positions from the rear-axle centre, m

    The non-holonomic constraint (no lateral, no vertical velocity) holds at the rear
    axle: ``v_axle_m = [0, V, 0]``, ``V = speed - (omega x r_sensor)_y``; the IMU
    point moves with ``v_axle_m + omega x r_imu``.
    """
    return np.array(
        _imu_velocity_m_f(float(speed), _vec3(omega_nb_m), _vec3(r_sensor_m), _vec3(r_imu_m))
    )


def transport_turn_bound(dv_n: np.ndarray, lat: float, h: float, dt: float) -> np.ndarray:
    """|Turn| of the DR's navigation frame per ENU axis, rad, (3,), that a DR velocity
    wrong by ``dv_n`` (ENU, m/s) puts into its attitude over ``dt`` s: the DR turns its
    frame with the transport rate of its own velocity (:func:`dr_update`), which is linear
    in the velocity, so the error's turn is the transport rate of ``dv_n`` itself
    (:func:`align.earth.omega_in_f`)."""
    ve, vn, _ = _vec3(dv_n)
    return np.array(transport_turn_bound_f(ve, vn, float(lat), float(h), float(dt)))


@jit
def transport_turn_bound_f(
    ve: float, vn: float, lat: float, h: float, dt: float
) -> tuple[float, float, float]:
    """:func:`transport_turn_bound` of the velocity error's east and north ``ve``, ``vn``."""
    _, _, wen_e, wen_n, wen_u, _, _, _ = omega_in_f(lat, h, ve, vn)
    return abs(wen_e) * dt, abs(wen_n) * dt, abs(wen_u) * dt


@jit
def _position_f(
    lat: float, lon: float, h: float, ve: float, vn: float, vu: float, dt: float
) -> tuple[float, float, float]:
    """Curvilinear position update with the mean ENU velocity, radii at mid-interval."""
    hd = 0.5 * dt
    rm0, _ = radii_f(lat)
    lat_m = lat + hd * vn / (rm0 + h)
    h_m = h + hd * vu
    rm, rn = radii_f(lat_m)
    return (
        lat + dt * vn / (rm + h_m),
        lon + dt * ve / ((rn + h_m) * math.cos(lat_m)),
        h + dt * vu,
    )


@jit
def _omega_in_mid(
    lat: float, h: float, ve: float, vn: float, vu: float, dt: float
) -> tuple[float, float, float]:
    """omega_in_n at the mid-interval position extrapolated with velocity v."""
    rm, _ = radii_f(lat)
    rmh = rm + h
    wie_n, wie_u, wen_e, wen_n, wen_u, _, _, _ = omega_in_f(
        lat + 0.5 * dt * vn / rmh, h + 0.5 * dt * vu, ve, vn
    )
    return wen_e, wie_n + wen_n, wie_u + wen_u


def dr_update(
    state: DRState,
    dtheta_b: np.ndarray,
    dtheta_prev_b: np.ndarray,
    v_imu_n: np.ndarray,
    dt: float,
) -> DRState:
    """Propagate the DR over one IMU interval of length ``dt`` (s).

    dtheta_b, dtheta_prev_b : (3,) rad, gyro increments of this and the previous interval
    v_imu_n : (3,) m/s, ENU, mean velocity of the IMU point over the interval (e.g. the
              average of the radar-derived velocities at its ends); it also gives the
              transport rate of the attitude update
    """
    ve, vn, vu = _vec3(v_imu_n)
    ax, ay, az = _vec3(dtheta_b)
    px, py, pz = _vec3(dtheta_prev_b)
    wx, wy, wz = _omega_in_mid(state.lat, state.h, ve, vn, vu, dt)
    C1 = _attitude_f(mat9(state.C_b_n), ax, ay, az, px, py, pz, wx * dt, wy * dt, wz * dt)
    lat, lon, h = _position_f(state.lat, state.lon, state.h, ve, vn, vu, dt)
    return DRState(state.t + dt, np.array(C1).reshape(3, 3), lat, lon, h)


@dataclass(frozen=True)
class DrRecord:
    """Fields of the DeadReckoning state record (float64; :func:`compiled.record_dtype`):
    attitude ``C`` = C_b_n row-major, position, the velocity ``v`` at the last sample,
    the previous gyro increment, the "has a velocity" flag and the step counter ``n``."""

    C: np.ndarray = field(metadata={"shape": (9,)})
    lat: float
    lon: float
    h: float
    v: np.ndarray = field(metadata={"shape": (3,)})
    dtheta_prev: np.ndarray = field(metadata={"shape": (3,)})
    has_v: float
    n: float


@dataclass(frozen=True)
class DrParams:
    """Fields of the DeadReckoning parameter record: the installation ``C_m_b``
    (row-major) and the radar and IMU lever arms, m."""

    C_m_b: np.ndarray = field(metadata={"shape": (9,)})
    r_sensor: np.ndarray = field(metadata={"shape": (3,)})
    r_imu: np.ndarray = field(metadata={"shape": (3,)})


DR_VIEW = record_view(DrRecord)
DR_PARAMS_VIEW = record_view(DrParams)


@jit
def _dr_step(
    state: np.ndarray,
    params: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    speed: float,
    dt: float,
) -> None:
    """One DR interval in place on the :class:`DrRecord` storage ``state`` with the
    :class:`DrParams` storage ``params``."""
    d = state.view(DR_VIEW)[0]
    p = params.view(DR_PARAMS_VIEW)[0]
    a, v, c = d.dtheta_prev, d.v, d.C
    px, py, pz = a[0], a[1], a[2]
    has_v = d.has_v != 0.0
    ve0, vn0, vu0 = (v[0], v[1], v[2]) if has_v else (0.0, 0.0, 0.0)
    lat, lon, h = d.lat, d.lon, d.h
    wx, wy, wz = _omega_in_mid(lat, h, ve0, vn0, vu0, dt)
    C0 = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8])
    C1 = _attitude_f(C0, ax, ay, az, px, py, pz, wx * dt, wy * dt, wz * dt)

    # rate of b against n over the interval, then in m (C_b_m = C_m_b^T)
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C0
    inv = 1.0 / dt
    ox = ax * inv - (c0 * wx + c3 * wy + c6 * wz)
    oy = ay * inv - (c1 * wx + c4 * wy + c7 * wz)
    oz = az * inv - (c2 * wx + c5 * wy + c8 * wz)
    m = p.C_m_b
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]
    w_m = (m0 * ox + m3 * oy + m6 * oz, m1 * ox + m4 * oy + m7 * oz, m2 * ox + m5 * oy + m8 * oz)
    rs, ri = p.r_sensor, p.r_imu
    vmx, vmy, vmz = _imu_velocity_m_f(speed, w_m, (rs[0], rs[1], rs[2]), (ri[0], ri[1], ri[2]))
    vbx = m0 * vmx + m1 * vmy + m2 * vmz
    vby = m3 * vmx + m4 * vmy + m5 * vmz
    vbz = m6 * vmx + m7 * vmy + m8 * vmz
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C1
    v1e = c0 * vbx + c1 * vby + c2 * vbz
    v1n = c3 * vbx + c4 * vby + c5 * vbz
    v1u = c6 * vbx + c7 * vby + c8 * vbz
    if not has_v:
        ve0, vn0, vu0 = v1e, v1n, v1u
    d.lat, d.lon, d.h = _position_f(
        lat, lon, h, 0.5 * (ve0 + v1e), 0.5 * (vn0 + v1n), 0.5 * (vu0 + v1u), dt
    )
    n = d.n + 1.0
    if n % _REORTHO_EVERY == 0.0:
        C1 = _reorthonormalize(C1)
    for i in range(9):
        c[i] = C1[i]
    v[0], v[1], v[2] = v1e, v1n, v1u
    a[0], a[1], a[2] = ax, ay, az
    d.has_v = 1.0
    d.n = n


@jit
def _dr_correct(
    state: np.ndarray,
    px: float,
    py: float,
    pz: float,
    dlat: float,
    dlon: float,
    dh: float,
) -> None:
    """:meth:`DeadReckoning.correct` on the :class:`DrRecord` storage ``state``."""
    d = state.view(DR_VIEW)[0]
    c, v = d.C, d.v
    R = exp_skew_f(px, py, pz)
    C1 = mul_f(R, (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]))
    for i in range(9):
        c[i] = C1[i]
    # the stored end velocity feeds the next trapezoid: rotate it consistently
    # (it is zero, and stays zero, before the first sample)
    ve, vn, vu = v[0], v[1], v[2]
    v[0] = R[0] * ve + R[1] * vn + R[2] * vu
    v[1] = R[3] * ve + R[4] * vn + R[5] * vu
    v[2] = R[6] * ve + R[7] * vn + R[8] * vu
    d.lat -= dlat
    d.lon -= dlon
    d.h -= dh


class DeadReckoning:
    """Stateful DR: feed each IMU sample with the latest radar speed.

    C_m_b      : (3, 3) installation matrix (vehicle m to IMU b), the current estimate;
                 the aligner updates it with :meth:`set_installation`
    r_sensor_m, r_imu_m : (3,) m, radar and IMU lever arms from the rear-axle centre, m

    The speed is taken as valid at the end of each IMU interval; the first interval
    integrates with the velocity at its end (no earlier velocity exists). The state is
    held in one :class:`DrRecord` (and the parameters in a :class:`DrParams` record)
    that the compiled kernel updates in place.
    """

    __slots__ = ("_cache", "_f", "_par", "_pf", "_rec", "_t")

    def __init__(
        self,
        state: DRState,
        C_m_b: np.ndarray | None = None,
        r_sensor_m: np.ndarray | None = None,
        r_imu_m: np.ndarray | None = None,
    ) -> None:
        self._rec = new_record(DrRecord)
        self._par = new_record(DrParams)
        self._f, self._pf = fields(self._rec, DrRecord), fields(self._par, DrParams)
        self._set(state)
        self.set_installation(np.eye(3) if C_m_b is None else C_m_b)
        if r_sensor_m is not None:
            self._pf.r_sensor[:] = _vec3(np.asarray(r_sensor_m))
        if r_imu_m is not None:
            self._pf.r_imu[:] = _vec3(np.asarray(r_imu_m))

    def _set(self, state: DRState) -> None:
        d = self._f
        self._t = float(state.t)
        d.C[:] = np.asarray(state.C_b_n, dtype=float).ravel()
        d.lat, d.lon, d.h = float(state.lat), float(state.lon), float(state.h)
        self._cache: DRState | None = state

    def set_installation(self, C_m_b: np.ndarray) -> None:
        """Use a new installation estimate ``C_m_b`` (3, 3) from the next sample on."""
        self._pf.C_m_b[:] = np.asarray(C_m_b, dtype=float).ravel()

    @property
    def record(self) -> np.ndarray:
        """The :class:`DrRecord` storage (float64) the compiled kernels advance in place
        (a fused kernel that does so must call :meth:`advanced_to`)."""
        return self._rec

    @property
    def params(self) -> np.ndarray:
        """The :class:`DrParams` storage (installation, lever arms)."""
        return self._par

    @property
    def state(self) -> DRState:
        if self._cache is None:
            d = self._f
            self._cache = DRState(
                self._t,
                d.C.reshape(3, 3).copy(),
                float(d.lat),
                float(d.lon),
                float(d.h),
            )
        return self._cache

    @state.setter
    def state(self, state: DRState) -> None:
        self._set(state)

    @property
    def v_n(self) -> np.ndarray:
        """(3,) m/s, ENU: the DR velocity of the IMU point at the last sample (zeros
        before the first)."""
        return self._f.v.copy()

    def propagate(self, t: float, dtheta_b: np.ndarray, speed: float) -> None:
        """Process the gyro increment over (self.t, t] with the radar speed at t."""
        ax, ay, az = _vec3(dtheta_b)
        _dr_step(self._rec, self._par, ax, ay, az, float(speed), t - self._t)
        self._t = t
        self._cache = None

    def advanced_to(self, t: float) -> None:
        """The record was advanced in place to ``t`` by a fused kernel (the
        navigator's per-sample step): take the time, drop the cached state."""
        self._t = t
        self._cache = None

    def step(self, imu: ImuSample, speed: float) -> DRState:
        """Process one IMU sample with the radar speed (m/s) valid at ``imu.t``."""
        self.propagate(imu.t, imu.dtheta_b, speed)
        return self.state

    def correct(self, phi_D: np.ndarray, dlat: float, dlon: float, dh: float) -> None:
        """Closed-loop feedback of estimated DR errors (computed minus true).

        phi_D : (3,) rad, ``C_b_n_DR = (I - [phi_D x]) C_b_n_true``; applied as
                ``C_b_n <- exp([phi_D x]) C_b_n``
        dlat, dlon : rad; dh : m; ``lat <- lat - dlat`` etc.
        """
        _dr_correct(self._rec, *_vec3(phi_D), float(dlat), float(dlon), float(dh))
        self._cache = None
