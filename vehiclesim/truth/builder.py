"""Ground truth in the project's conventions, from the physics' chassis states.

:class:`TruthBuilder` turns the stream of :class:`~vehiclesim.truth.types.ChassisState`
(one per physics step) into :class:`TruthRow` records, appended to a row sink such as
:class:`~vehiclesim.truth.truth_log.TruthLog` (the column store, CSV and npz).

Conventions (DESIGN.md section 3)
---------------------------------
- The flat world w is taken as the LOCAL ENU frame at the current position:
  ``C_m_n = C_m_w``, ``v_n = v_w``, ``omega_nm_m = omega_wm_m``. The position in w is
  never used for geodesy.
- Latitude, longitude and height are integrated from ``v_n`` with the curvilinear
  equations, from the scenario origin (which is the m origin, the rear axle centre).
  Rule, per physics step (t0, t1]: the velocity is linear in between, so the exact
  displacement is trapezoidal, ``dh = dt (vU0 + vU1)/2``; ``dlat = dt (vN0 + vN1)/2 /
  (R_M(lat0) + h_mid)``, ``dlon = dt (vE0 + vE1)/2 / ((R_N(lat0) + h_mid) cos lat0)``
  with the radii at the start latitude (their change over one step is ~1e-9 relative,
  so this costs less than 1e-9 m per km).
- The IMU point ``P = O + C_m_n r_imu_m`` moves with ``v_imu_n = v_n + C_m_n (omega_wm_m x
  r_imu_m)``; its geodetic position is integrated from ``v_imu_n`` with the same rule,
  starting at the origin offset by ``C_m_n r_imu_m`` at t = 0. This is the truth the SINS
  must reproduce.
- Installation: the IMU frame b is the vehicle frame m rotated by the installation
  angles alpha (``sensors.imu.installation_arcmin``, about x, y, z):
  ``C_b_m = rotation_matrix_from_rotvec(alpha)`` (align/__init__), ``C_b_n = C_m_n C_b_m``.
  Checked numerically (tests/test_truth.py): for a car moving with ``v_m = [0, V, 0]``
  the velocity in b is ``C_m_b v_m = [+alpha_z V, V, -alpha_x V]`` to first order. This
  is the opposite sign of DESIGN.md section 5's "-alpha_z V, alpha_x V", which belongs to
  ``C_b_m = I - [alpha x]``; the project keeps the package convention (the filter's
  error model and measurement builders use the same ``C_b_m``). The installation is
  geometry, not a sensor error: ``sensors.ideal`` does not switch it off.
- ``side_slip_deg``: at the rear axle (m origin), the angle from the horizontal
  projection of the forward axis y_m to the horizontal velocity, counter-clockwise
  (+ when the car slides with its velocity pointing left of its nose), in [-180, 180);
  0 below 0.1 m/s horizontal speed where it is undefined.
- ``airborne``: 1 when no wheel is in contact.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from align.earth import radii_f
from align.rotations import (
    quat_from_matrix_f,
    rotation_matrix_from_rotvec,
)
from align.units import ARCMIN
from compiled import jit
from vehiclesim.scenario import Scenario
from vehiclesim.truth.truth_log import TruthColumns
from vehiclesim.truth.truth_row import (
    _CBN,
    _IMU_LAT,
    _IMU_V,
    _LAT,
    _OMEGA,
    _QB,
    _QM,
    _SCALAR_INDEX,
    _SLIP,
    _V,
    _WHEELS,
    TruthRow,
)
from vehiclesim.truth.types import ChassisBlock, ChassisState

SIDE_SLIP_MIN_SPEED = 0.1  # m/s: below, the velocity direction is noise


def C_b_m_from_installation(installation_arcmin: tuple[float, float, float]) -> np.ndarray:
    """``C_b_m`` (3, 3) from the installation angles of b against m (arcmin, x y z)."""
    return rotation_matrix_from_rotvec(np.asarray(installation_arcmin, dtype=float) * ARCMIN)


@jit
def geodetic_step(
    lat: float,
    lon: float,
    h: float,
    v0: tuple[float, float, float],
    v1: tuple[float, float, float],
    dt: float,
) -> tuple[float, float, float]:
    """Advance ``(lat, lon, h)`` (rad, rad, m) over dt (s) with the ENU velocity going
    linearly from v0 to v1 (m/s): trapezoidal displacement, radii at the start latitude."""
    ve = 0.5 * (v0[0] + v1[0])
    vn = 0.5 * (v0[1] + v1[1])
    vu = 0.5 * (v0[2] + v1[2])
    h_mid = h + 0.5 * dt * vu
    rm, rn = radii_f(lat)
    return (
        lat + dt * vn / (rm + h_mid),
        lon + dt * ve / ((rn + h_mid) * math.cos(lat)),
        h + dt * vu,
    )


@jit
def offset_geodetic(
    lat: float, lon: float, h: float, d_n: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Geodetic position of a point offset by the small ENU vector d_n (m) from (lat, lon, h)."""
    rm, rn = radii_f(lat)
    return (
        lat + d_n[1] / (rm + h),
        lon + d_n[0] / ((rn + h) * math.cos(lat)),
        h + d_n[2],
    )


@jit
def side_slip_deg_f(ve: float, vn: float, c01: float, c11: float) -> float:
    """:func:`side_slip_deg` from the ENU velocity's horizontal part and ``C_m_n[0, 1]``,
    ``C_m_n[1, 1]`` (the horizontal projection of the forward axis y_m)."""
    if math.hypot(ve, vn) < SIDE_SLIP_MIN_SPEED:
        return 0.0
    course = math.atan2(-ve, vn)  # counter-clockwise from north, like yaw
    yaw = math.atan2(-c01, c11)
    return (math.degrees(course - yaw) + 180.0) % 360.0 - 180.0


def side_slip_deg(v_n: tuple[float, float, float], C_m_n: list[list[float]]) -> float:
    """Chassis side-slip angle in degrees (see the module docstring), at the point whose
    ENU velocity is v_n; C_m_n as nested lists or a (3, 3) array."""
    return side_slip_deg_f(float(v_n[0]), float(v_n[1]), float(C_m_n[0][1]), float(C_m_n[1][1]))


@jit
def truth_step_f(
    state: np.ndarray,
    params: np.ndarray,
    t: float,
    C: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    wheel_omega: np.ndarray,
    load: np.ndarray,
    contact: np.ndarray,
    slip_ratio: np.ndarray,
    slip_angle: np.ndarray,
    steer: np.ndarray,
    out: np.ndarray,
) -> None:
    """One physics step of :class:`TruthBuilder` (compiled kernel).

    state  : (14,) has-previous flag, previous t, lat, lon, h, IMU lat, lon, h, the m
             origin's and the IMU point's previous ENU velocity (updated in place)
    params : (15,) origin lat, lon (rad), h (m), lever arm r_imu_m (m), C_b_m row-major
    t, C, v, w : the chassis state (C_m_w (3, 3), v_w (3,) m/s, omega_wm_m (3,) rad/s)
    wheel_* : the WheelState arrays, (4,) each (contact bool)
    out    : (len(TRUTH_LOG_COLUMNS) + 9,) the row of TRUTH_LOG_COLUMNS, then C_b_n
    """
    c00, c01, c02 = C[0, 0], C[0, 1], C[0, 2]
    c10, c11, c12 = C[1, 0], C[1, 1], C[1, 2]
    c20, c21, c22 = C[2, 0], C[2, 1], C[2, 2]
    vv = (v[0], v[1], v[2])
    wx, wy, wz = w[0], w[1], w[2]
    rx, ry, rz = params[3], params[4], params[5]
    # lever-arm velocity omega x r in m, then in n
    ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    vi = (
        vv[0] + c00 * ux + c01 * uy + c02 * uz,
        vv[1] + c10 * ux + c11 * uy + c12 * uz,
        vv[2] + c20 * ux + c21 * uy + c22 * uz,
    )
    if state[0] == 0.0:
        lat, lon, h = params[0], params[1], params[2]
        d_n = (
            c00 * rx + c01 * ry + c02 * rz,
            c10 * rx + c11 * ry + c12 * rz,
            c20 * rx + c21 * ry + c22 * rz,
        )
        ilat, ilon, ih = offset_geodetic(lat, lon, h, d_n)
    else:
        dt = t - state[1]
        v0 = (state[8], state[9], state[10])
        vi0 = (state[11], state[12], state[13])
        lat, lon, h = geodetic_step(state[2], state[3], state[4], v0, vv, dt)
        ilat, ilon, ih = geodetic_step(state[5], state[6], state[7], vi0, vi, dt)
    state[0] = 1.0
    state[1] = t
    state[2], state[3], state[4] = lat, lon, h
    state[5], state[6], state[7] = ilat, ilon, ih
    for i in range(3):
        state[8 + i] = vv[i]
        state[11 + i] = vi[i]
        out[_V + i] = vv[i]
        out[_OMEGA + i] = w[i]
        out[_IMU_V + i] = vi[i]
    out[0] = t
    out[_LAT], out[_LAT + 1], out[_LAT + 2] = lat, lon, h
    out[_IMU_LAT], out[_IMU_LAT + 1], out[_IMU_LAT + 2] = ilat, ilon, ih
    q = quat_from_matrix_f((c00, c01, c02, c10, c11, c12, c20, c21, c22))
    airborne = 1.0
    for k in range(4):
        out[_QM + k] = q[k]
        out[_WHEELS + k] = wheel_omega[k]
        out[_WHEELS + 4 + k] = load[k]
        out[_WHEELS + 8 + k] = 1.0 if contact[k] else 0.0
        out[_WHEELS + 12 + k] = slip_ratio[k]
        out[_WHEELS + 16 + k] = slip_angle[k]
        out[_WHEELS + 20 + k] = steer[k]
        if contact[k]:
            airborne = 0.0
    out[_SLIP] = side_slip_deg_f(vv[0], vv[1], c01, c11)
    out[_SLIP + 1] = airborne
    # C_b_n = C_m_n C_b_m
    for i in range(3):
        for j in range(3):
            out[_CBN + 3 * i + j] = (
                C[i, 0] * params[6 + j] + C[i, 1] * params[9 + j] + C[i, 2] * params[12 + j]
            )
    b = out[_CBN:]
    qb = quat_from_matrix_f((b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]))
    for k in range(4):
        out[_QB + k] = qb[k]


@jit
def truth_block_f(
    state: np.ndarray,
    params: np.ndarray,
    t: np.ndarray,
    C: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    wheel_omega: np.ndarray,
    load: np.ndarray,
    contact: np.ndarray,
    slip_ratio: np.ndarray,
    slip_angle: np.ndarray,
    steer: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`truth_step_f` over consecutive states (row i of each array; ``out`` (n,
    len(TRUTH_LOG_COLUMNS) + 9)): one call for a block, the same arithmetic per row."""
    for i in range(t.shape[0]):
        truth_step_f(
            state,
            params,
            t[i],
            C[i],
            v[i],
            w[i],
            wheel_omega[i],
            load[i],
            contact[i],
            slip_ratio[i],
            slip_angle[i],
            steer[i],
            out[i],
        )


class RowSink(Protocol):
    """Where a :class:`TruthBuilder` appends its rows (:class:`~vehiclesim.truth.truth_log.
    TruthLog`)."""

    def append(self, row: TruthRow) -> None: ...


class TruthBuilder:
    """Consume chassis states one by one (physics order) and build truth rows.

    ``step(state)`` returns the :class:`TruthRow` and, if a ``log`` was given, appends
    it there.
    """

    def __init__(self, scenario: Scenario, log: RowSink | None = None) -> None:
        o = scenario.origin
        origin = (math.radians(o.lat_deg), math.radians(o.lon_deg), float(o.h_m))
        r_imu = tuple(float(x) for x in scenario.sensors.imu.lever_arm_m)
        self.C_b_m = C_b_m_from_installation(scenario.sensors.imu.installation_arcmin)
        self._params = np.array(origin + r_imu + tuple(self.C_b_m.ravel().tolist()))
        self._state = np.zeros(14)
        self.log = log
        self._prev: TruthRow | None = None

    @property
    def last(self) -> TruthRow | None:
        return self._prev

    def step(self, state: ChassisState) -> TruthRow:
        w = state.wheels
        out = np.empty(_CBN + 9)
        truth_step_f(
            self._state,
            self._params,
            state.t,
            state.C_m_w,
            state.v_w,
            state.omega_wm_m,
            w.omega,
            w.load,
            w.in_contact,
            w.slip_ratio,
            w.slip_angle,
            w.steer,
            out,
        )
        f = out.tolist()
        values = out[:_CBN]
        row = TruthRow(
            state.t,
            f[_LAT],
            f[_LAT + 1],
            f[_LAT + 2],
            state.v_w,
            state.C_m_w,
            state.omega_wm_m,
            f[_IMU_LAT],
            f[_IMU_LAT + 1],
            f[_IMU_LAT + 2],
            out[_IMU_V : _IMU_V + 3],
            out[_CBN:].reshape(3, 3),
            w,
            f[_SLIP],
            f[_SLIP + 1] > 0.5,
            values,
        )
        self._prev = row
        if self.log is not None:
            self.log.append(row)
        return row

    def step_block(self, block: ChassisBlock) -> list[TruthRow]:
        """:meth:`step` over a block of consecutive states (one compiled call): the same
        rows, bit for bit, as stepping them one by one."""
        rows = list(self.block_columns(block).views())
        if rows:
            self._prev = rows[-1]  # the very row returned, as stepping leaves it
        return rows

    def block_columns(self, block: ChassisBlock) -> TruthColumns:
        """The rows of :meth:`step_block` as columns (no row is made: the sensors and a
        run's blocks take columns), logged as stepping logs them."""
        w = block.wheels
        out = np.empty((block.t.shape[0], _CBN + 9))
        truth_block_f(
            self._state,
            self._params,
            block.t,
            block.C_m_w,
            block.v_w,
            block.omega_wm_m,
            w.omega,
            w.load,
            w.in_contact,
            w.slip_ratio,
            w.slip_angle,
            w.steer,
            out,
        )
        columns = TruthColumns(
            out[:, _SCALAR_INDEX],
            block.v_w,
            block.C_m_w,
            block.omega_wm_m,
            out[:, _IMU_V : _IMU_V + 3],
            out[:, _CBN:].reshape(-1, 3, 3),
            w,
            out[:, _SLIP + 1] > 0.5,
            out[:, :_CBN],
        )
        if len(columns):
            self._prev = columns.row(len(columns) - 1)
        if self.log is not None:
            self.log.append_block(columns.values)  # type: ignore[arg-type]
        return columns
