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
from dataclasses import dataclass

import numpy as np

from align import earth
from align.messages import ImuSample
from align.strapdown import (
    _REORTHO_EVERY,
    Mat9,
    _attitude_f,
    _exp_skew,
    _mat9,
    _mul,
    _omega_in,
    _reorthonormalize,
    _vec3,
    attitude_update,
)

__all__ = [
    "DRState",
    "DeadReckoning",
    "attitude_update",
    "dr_update",
    "imu_velocity_m_from_speed",
]

_A = earth.A
_E2 = earth.E2


@dataclass(frozen=True, slots=True)
class DRState:
    """DR state at time ``t`` (s): attitude ``C_b_n`` (3, 3) b to ENU; geodetic ``lat``,
    ``lon`` (rad) and ``h`` (m) of the IMU point."""

    t: float
    C_b_n: np.ndarray
    lat: float
    lon: float
    h: float


def _cross(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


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


def _position_f(
    lat: float, lon: float, h: float, ve: float, vn: float, vu: float, dt: float
) -> tuple[float, float, float]:
    """Curvilinear position update with the mean ENU velocity, radii at mid-interval."""
    hd = 0.5 * dt
    s0 = math.sin(lat)
    w2 = 1.0 - _E2 * s0 * s0
    rn0 = _A / math.sqrt(w2)
    lat_m = lat + hd * vn / (rn0 * (1.0 - _E2) / w2 + h)
    h_m = h + hd * vu
    s = math.sin(lat_m)
    w2 = 1.0 - _E2 * s * s
    rn = _A / math.sqrt(w2)
    rm = rn * (1.0 - _E2) / w2
    return (
        lat + dt * vn / (rm + h_m),
        lon + dt * ve / ((rn + h_m) * math.cos(lat_m)),
        h + dt * vu,
    )


def _omega_in_mid(
    lat: float, h: float, ve: float, vn: float, vu: float, dt: float
) -> tuple[float, float, float]:
    """omega_in_n at the mid-interval position extrapolated with velocity v."""
    s0 = math.sin(lat)
    w2 = 1.0 - _E2 * s0 * s0
    rmh = _A * (1.0 - _E2) / (w2 * math.sqrt(w2)) + h
    wie_n, wie_u, wen_e, wen_n, wen_u, _, _, _ = _omega_in(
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
    C1 = _attitude_f(
        _mat9(state.C_b_n), ax, ay, az, px, py, pz, wx * dt, wy * dt, wz * dt
    )
    lat, lon, h = _position_f(state.lat, state.lon, state.h, ve, vn, vu, dt)
    return DRState(state.t + dt, np.array(C1).reshape(3, 3), lat, lon, h)


class DeadReckoning:
    """Stateful DR: feed each IMU sample with the latest radar speed.

    C_m_b      : (3, 3) installation matrix (vehicle m to IMU b), the current estimate;
                 the aligner updates it with :meth:`set_installation`
    r_sensor_m, r_imu_m : (3,) m, radar and IMU lever arms from the rear-axle centre, m

    The speed is taken as valid at the end of each IMU interval; the first interval
    integrates with the velocity at its end (no earlier velocity exists).
    """

    __slots__ = (
        "_C", "_Cmb", "_a_prev", "_cache", "_h", "_lat", "_lon", "_n", "_r_i", "_r_s", "_t", "_v",
    )

    def __init__(
        self,
        state: DRState,
        C_m_b: np.ndarray | None = None,
        r_sensor_m: np.ndarray | None = None,
        r_imu_m: np.ndarray | None = None,
    ) -> None:
        self._set(state)
        self.set_installation(np.eye(3) if C_m_b is None else C_m_b)
        self._r_s = (0.0, 0.0, 0.0) if r_sensor_m is None else _vec3(np.asarray(r_sensor_m))
        self._r_i = (0.0, 0.0, 0.0) if r_imu_m is None else _vec3(np.asarray(r_imu_m))
        self._a_prev = (0.0, 0.0, 0.0)
        self._v: tuple[float, float, float] | None = None
        self._n = 0

    def _set(self, state: DRState) -> None:
        self._t = float(state.t)
        self._C: Mat9 = _mat9(np.asarray(state.C_b_n, dtype=float))
        self._lat, self._lon, self._h = float(state.lat), float(state.lon), float(state.h)
        self._cache: DRState | None = state

    def set_installation(self, C_m_b: np.ndarray) -> None:
        """Use a new installation estimate ``C_m_b`` (3, 3) from the next sample on."""
        self._Cmb: Mat9 = _mat9(np.asarray(C_m_b, dtype=float))

    @property
    def state(self) -> DRState:
        if self._cache is None:
            self._cache = DRState(
                self._t, np.array(self._C).reshape(3, 3), self._lat, self._lon, self._h
            )
        return self._cache

    @state.setter
    def state(self, state: DRState) -> None:
        self._set(state)

    @property
    def v_n(self) -> np.ndarray:
        """(3,) m/s, ENU: the DR velocity of the IMU point at the last sample (zeros
        before the first)."""
        return np.array(self._v if self._v is not None else (0.0, 0.0, 0.0))

    def propagate(self, t: float, dtheta_b: np.ndarray, speed: float) -> None:
        """Process the gyro increment over (self.t, t] with the radar speed at t."""
        dt = t - self._t
        a = _vec3(dtheta_b)
        ax, ay, az = a
        px, py, pz = self._a_prev
        v_prev = self._v
        ve0, vn0, vu0 = v_prev if v_prev is not None else (0.0, 0.0, 0.0)
        wx, wy, wz = _omega_in_mid(self._lat, self._h, ve0, vn0, vu0, dt)
        C0 = self._C
        C1 = _attitude_f(C0, ax, ay, az, px, py, pz, wx * dt, wy * dt, wz * dt)

        # rate of b against n over the interval, then in m (C_b_m = C_m_b^T)
        c0, c1, c2, c3, c4, c5, c6, c7, c8 = C0
        inv = 1.0 / dt
        ox = ax * inv - (c0 * wx + c3 * wy + c6 * wz)
        oy = ay * inv - (c1 * wx + c4 * wy + c7 * wz)
        oz = az * inv - (c2 * wx + c5 * wy + c8 * wz)
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = self._Cmb
        w_m = (m0 * ox + m3 * oy + m6 * oz, m1 * ox + m4 * oy + m7 * oz,
               m2 * ox + m5 * oy + m8 * oz)
        vmx, vmy, vmz = _imu_velocity_m_f(float(speed), w_m, self._r_s, self._r_i)
        vbx = m0 * vmx + m1 * vmy + m2 * vmz
        vby = m3 * vmx + m4 * vmy + m5 * vmz
        vbz = m6 * vmx + m7 * vmy + m8 * vmz
        c0, c1, c2, c3, c4, c5, c6, c7, c8 = C1
        v1 = (c0 * vbx + c1 * vby + c2 * vbz, c3 * vbx + c4 * vby + c5 * vbz,
              c6 * vbx + c7 * vby + c8 * vbz)
        if v_prev is None:
            v_prev = v1
        self._lat, self._lon, self._h = _position_f(
            self._lat, self._lon, self._h,
            0.5 * (v_prev[0] + v1[0]), 0.5 * (v_prev[1] + v1[1]), 0.5 * (v_prev[2] + v1[2]),
            dt,
        )
        self._C = C1
        self._v = v1
        self._t = t
        self._a_prev = a
        self._cache = None
        self._n += 1
        if self._n % _REORTHO_EVERY == 0:
            self._C = _reorthonormalize(self._C)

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
        R = _exp_skew(*_vec3(phi_D))
        self._C = _mul(R, self._C)
        if self._v is not None:
            # the stored end velocity feeds the next trapezoid: rotate it consistently
            x, y, z = self._v
            self._v = (R[0] * x + R[1] * y + R[2] * z, R[3] * x + R[4] * y + R[5] * z,
                       R[6] * x + R[7] * y + R[8] * z)
        self._lat -= float(dlat)
        self._lon -= float(dlon)
        self._h -= float(dh)
        self._cache = None
