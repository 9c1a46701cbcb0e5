"""One physics step's ground truth as a record: :class:`TruthRow` and its columns.

:data:`TRUTH_LOG_COLUMNS` is the physics-rate truth as a table (the m origin, the wheels,
the IMU point), the layout :class:`~vehiclesim.truth.truth_log.TruthLog`, ``truth.csv``
and ``truth_physics.npz`` share; :func:`truth_rows_of` makes rows of whole arrays (the
truth builder's blocks, a saved log), :func:`truth_row_values` and
:func:`sensor_log_truth_values` turn a row back into that table's and the sensor log's
values. Conventions: :mod:`vehiclesim.truth.builder`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from align.rotations import mat9, quat_from_matrix_f
from vehiclesim.truth.types import WHEEL_NAMES, WheelState


def _wheel_cols(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}_{w}" for w in WHEEL_NAMES)


TRUTH_LOG_COLUMNS: tuple[str, ...] = (
    (
        "t",
        "lat",
        "lon",
        "h",
        "v_e",
        "v_n",
        "v_u",
        "q_w",
        "q_x",
        "q_y",
        "q_z",
        "omega_x",
        "omega_y",
        "omega_z",
    )
    + _wheel_cols("wheel_omega")
    + _wheel_cols("load")
    + _wheel_cols("contact")
    + _wheel_cols("slip_ratio")
    + _wheel_cols("slip_angle")
    + _wheel_cols("steer")
    + (
        "side_slip_deg",
        "airborne",
        "imu_lat",
        "imu_lon",
        "imu_h",
        "imu_v_e",
        "imu_v_n",
        "imu_v_u",
        "imu_q_w",
        "imu_q_x",
        "imu_q_y",
        "imu_q_z",
    )
)
"""Columns of :class:`TruthLog`: of the m origin (q = C_m^n, omega = omega_wm_m), per-wheel
values (rad/s, N, 0/1, -, rad, rad), then the IMU point (q = C_b^n)."""

_COL = {c: i for i, c in enumerate(TRUTH_LOG_COLUMNS)}
_N_COLS = len(TRUTH_LOG_COLUMNS)
# where the builder's kernel writes (positions in TRUTH_LOG_COLUMNS; C_b_n, row-major,
# follows the columns in the kernel's output)
_LAT, _V, _QM, _OMEGA = _COL["lat"], _COL["v_e"], _COL["q_w"], _COL["omega_x"]
_WHEELS, _SLIP = _COL["wheel_omega_fl"], _COL["side_slip_deg"]
_IMU_LAT, _IMU_V, _QB = _COL["imu_lat"], _COL["imu_v_e"], _COL["imu_q_w"]
_CBN = _N_COLS
_SENSOR_LOG_INDEX = np.array(
    [_COL["t"], _IMU_LAT, _IMU_LAT + 1, _IMU_LAT + 2, _IMU_V, _IMU_V + 1, _IMU_V + 2]
    + [_QB, _QB + 1, _QB + 2, _QB + 3, _SLIP, _SLIP + 1]
    + [_COL[c] for c in _wheel_cols("slip_ratio")]
)
"""Positions of :data:`align.logs.TRUTH_COLUMNS` (the sensor log's IMU-point truth) in a
row of :data:`TRUTH_LOG_COLUMNS`."""


@dataclass(slots=True)
class TruthRow:
    """Truth at one physics step (treat as read-only).

    Of the m origin (rear axle centre): ``lat, lon`` rad, ``h`` m, ``v_n`` (3,) m/s ENU,
    ``C_m_n`` (3, 3), ``omega_wm_m`` (3,) rad/s (= omega_nm_m by the convention).
    Of the IMU point: ``imu_lat, imu_lon, imu_h``, ``imu_v_n`` (3,), ``C_b_n`` (3, 3).
    ``wheels``: the physics' WheelState; ``side_slip_deg``; ``airborne``.
    ``values``: the same as one row of :data:`TRUTH_LOG_COLUMNS` (float64, the builder's
    or the saved log's), or None (then :func:`truth_row_values` computes it).
    """

    t: float
    lat: float
    lon: float
    h: float
    v_n: np.ndarray
    C_m_n: np.ndarray
    omega_wm_m: np.ndarray
    imu_lat: float
    imu_lon: float
    imu_h: float
    imu_v_n: np.ndarray
    C_b_n: np.ndarray
    wheels: WheelState
    side_slip_deg: float
    airborne: bool
    values: np.ndarray | None = None


def truth_rows_of(
    scalars: list[list[float]],
    v_n: np.ndarray,
    C_m_n: np.ndarray,
    omega_wm_m: np.ndarray,
    imu_v_n: np.ndarray,
    C_b_n: np.ndarray,
    wheels: WheelState,
    airborne: list[bool],
    values: np.ndarray | None,
) -> Iterator[TruthRow]:
    """:class:`TruthRow` records of consecutive steps, their arrays views of the given
    (n, ...) arrays (``wheels``: a WheelState of (n, 4) arrays); ``scalars`` per step
    t, lat, lon, h, imu_lat, imu_lon, imu_h, side_slip_deg; ``values`` (n, columns) or
    None."""
    # iterating the arrays makes the row views at C speed, not by indexing per row
    per_row = zip(
        scalars,
        v_n,
        C_m_n,
        omega_wm_m,
        imu_v_n,
        C_b_n,
        *wheels,  # omega, load, in_contact, slip_ratio, slip_angle, steer
        airborne,
        itertools.repeat(None) if values is None else values,
        strict=False,  # the repeat of None has no end
    )
    for scalar, v, Cm, w, vi, Cb, *wheel, air, vals in per_row:
        yield truth_row_of(scalar, v, Cm, w, vi, Cb, WheelState(*wheel), air, vals)


def truth_row_of(
    scalars: list[float],
    v_n: np.ndarray,
    C_m_n: np.ndarray,
    omega_wm_m: np.ndarray,
    imu_v_n: np.ndarray,
    C_b_n: np.ndarray,
    wheels: WheelState,
    airborne: bool,
    values: np.ndarray | None,
) -> TruthRow:
    """One step's :class:`TruthRow` from its values, ``scalars`` in the order of
    :func:`truth_rows_of`'s (t, lat, lon, h, imu_lat, imu_lon, imu_h, side_slip_deg)."""
    t, lat, lon, h, imu_lat, imu_lon, imu_h, slip = scalars
    return TruthRow(
        t, lat, lon, h, v_n, C_m_n, omega_wm_m, imu_lat, imu_lon, imu_h, imu_v_n, C_b_n,
        wheels, slip, airborne, values,
    )  # fmt: skip


_SCALAR_INDEX = [
    _COL[c] for c in ("t", "lat", "lon", "h", "imu_lat", "imu_lon", "imu_h", "side_slip_deg")
]


def truth_row_values(row: TruthRow) -> list[float] | np.ndarray:
    """The row as floats in the order of :data:`TRUTH_LOG_COLUMNS` (its ``values`` when
    it carries them)."""
    if row.values is not None:
        return row.values
    w = row.wheels
    v = row.v_n.tolist()
    vi = row.imu_v_n.tolist()
    return [
        row.t,
        row.lat,
        row.lon,
        row.h,
        v[0],
        v[1],
        v[2],
        *quat_from_matrix_f(mat9(row.C_m_n)),
        *row.omega_wm_m.tolist(),
        *w.omega.tolist(),
        *w.load.tolist(),
        *w.in_contact.astype(float).tolist(),
        *w.slip_ratio.tolist(),
        *w.slip_angle.tolist(),
        *w.steer.tolist(),
        row.side_slip_deg,
        float(row.airborne),
        row.imu_lat,
        row.imu_lon,
        row.imu_h,
        vi[0],
        vi[1],
        vi[2],
        *quat_from_matrix_f(mat9(row.C_b_n)),
    ]


def sensor_log_truth_values(row: TruthRow) -> np.ndarray:
    """The row in the order of :data:`align.logs.TRUTH_COLUMNS` (IMU-point truth for the
    open sensor-log format): those columns of :func:`truth_row_values`."""
    return np.asarray(truth_row_values(row), dtype=float)[_SENSOR_LOG_INDEX]
