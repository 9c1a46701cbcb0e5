"""The physics-rate truth log: :class:`TruthLog` stores truth rows column-wise (the columns
:data:`~vehiclesim.truth.truth_row.TRUTH_LOG_COLUMNS`), streams and reads CSV, loads a run's
``truth_physics.npz``; :func:`truth_columns` converts a log to our conventions as whole
arrays (:class:`TruthColumns`, what a replay's block-wise sensors read) and
:func:`truth_rows` gives its rows back as :class:`~vehiclesim.truth.truth_row.TruthRow`,
so a saved run replays without PyBullet.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from align.log_writer import CsvStreamWriter
from align.logs import LogFormatError, read_csv
from align.rotations import rotation_matrix_from_quat
from vehiclesim.truth.truth_row import (
    TRUTH_LOG_COLUMNS,
    TruthRow,
    _wheel_cols,
    truth_row_of,
    truth_row_values,
    truth_rows_of,
)
from vehiclesim.truth.types import WheelState


class TruthLog:
    """Column store of truth rows: a preallocated float64 array grown in chunks.

    ``log["lat"]`` is a view of one column (length ``len(log)``). With ``stream_to``
    every appended row is also streamed to that CSV (flushed about once a second, so a
    killed run keeps what was written).
    """

    def __init__(
        self,
        columns: tuple[str, ...] = TRUTH_LOG_COLUMNS,
        chunk_rows: int = 65536,
        stream_to: str | Path | None = None,
    ) -> None:
        self.columns = tuple(columns)
        self._index = {c: i for i, c in enumerate(self.columns)}
        self._chunk = int(chunk_rows)
        self._data = np.empty((self._chunk, len(self.columns)))
        self._n = 0
        self._stream = CsvStreamWriter(stream_to, self.columns) if stream_to else None

    def __len__(self) -> int:
        return self._n

    def append_values(self, values: list[float]) -> None:
        if self._n == self._data.shape[0]:
            self._data = np.concatenate((self._data, np.empty((self._chunk, len(self.columns)))))
        self._data[self._n] = values
        self._n += 1
        if self._stream is not None:
            self._stream.write_row(values)

    def append(self, row: TruthRow) -> None:
        self.append_values(truth_row_values(row))

    def append_block(self, values: np.ndarray) -> None:
        """Rows of values (n, columns) at once, as :meth:`append_values` one by one."""
        n = values.shape[0]
        while self._n + n > self._data.shape[0]:
            self._data = np.concatenate((self._data, np.empty((self._chunk, len(self.columns)))))
        self._data[self._n : self._n + n] = values
        self._n += n
        if self._stream is not None:
            self._stream.write_rows(values)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._data[: self._n, self._index[name]]

    @property
    def data(self) -> np.ndarray:
        """(rows, columns) view of everything appended so far."""
        return self._data[: self._n]

    def as_dict(self) -> dict[str, np.ndarray]:
        return {c: self[c] for c in self.columns}

    def close(self) -> None:
        """Flush and close the stream (if any)."""
        if self._stream is not None:
            self._stream.close()

    def save_csv(self, path: str | Path) -> None:
        with CsvStreamWriter(path, self.columns, flush_interval_s=1e9) as w:
            w.write_rows(self.data)

    @classmethod
    def load(cls, path: str | Path) -> TruthLog:
        """Read a CSV written by :meth:`save_csv` or by streaming."""
        path = Path(path)
        with open(path, encoding="ascii", errors="replace") as f:
            header = tuple(f.readline().strip().split(","))
        if not header or header[0] != "t":
            raise LogFormatError(f"{path}: line 1: not a truth CSV header")
        return cls.of(header, read_csv(path, header))

    @classmethod
    def of(cls, columns: tuple[str, ...], data: np.ndarray) -> TruthLog:
        """The log holding ``data`` (rows, columns) itself, not a copy."""
        log = cls(columns, chunk_rows=1)
        log._data, log._n = data, data.shape[0]
        log._chunk = max(1, data.shape[0])
        return log


def _matrices_from_quats(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) ``C_a_b`` from (N, 4) ``q_a_b``: :func:`rotation_matrix_from_quat` on
    every row at once (the same arithmetic, element by element)."""
    return rotation_matrix_from_quat(q.T).transpose(2, 0, 1).copy()


ROW_CHUNK = 4096


@dataclass(frozen=True)
class TruthColumns:
    """A saved truth log's rows as (n, ...) arrays in our conventions: ``scalars`` per
    row t, lat, lon, h, imu_lat, imu_lon, imu_h, side_slip_deg (n, 8); ``v_n``,
    ``imu_v_n``, ``omega_wm_m`` (n, 3); ``C_m_n``, ``C_b_n`` (n, 3, 3); ``wheels`` a
    WheelState of (n, 4) arrays; ``airborne`` (n,) bool; ``values`` (n, columns) when the
    log has every column of :data:`TRUTH_LOG_COLUMNS`, else None."""

    scalars: np.ndarray
    v_n: np.ndarray
    C_m_n: np.ndarray
    omega_wm_m: np.ndarray
    imu_v_n: np.ndarray
    C_b_n: np.ndarray
    wheels: WheelState
    airborne: np.ndarray
    values: np.ndarray | None

    def __len__(self) -> int:
        return self.scalars.shape[0]

    def take(self, index: np.ndarray | slice) -> TruthColumns:
        """The rows at ``index`` as columns of their own."""
        return TruthColumns(
            self.scalars[index],
            self.v_n[index],
            self.C_m_n[index],
            self.omega_wm_m[index],
            self.imu_v_n[index],
            self.C_b_n[index],
            WheelState._make([a[index] for a in self.wheels]),
            self.airborne[index],
            None if self.values is None else self.values[index],
        )

    def rows(self, index: np.ndarray | slice = slice(None)) -> Iterator[TruthRow]:
        """The rows at ``index`` (all by default) as :class:`TruthRow`, made a chunk at a
        time (a replay's first row costs no more than the first chunk)."""
        picked = np.arange(len(self))[index]
        for start in range(0, picked.shape[0], ROW_CHUNK):
            yield from self.take(picked[start : start + ROW_CHUNK]).views()

    def row(self, i: int) -> TruthRow:
        """Row ``i`` alone, as :meth:`rows` makes it (views of the columns' rows; indexed
        directly: 6 us against 19 us through :meth:`take`)."""
        return truth_row_of(
            self.scalars[i].tolist(),
            self.v_n[i],
            self.C_m_n[i],
            self.omega_wm_m[i],
            self.imu_v_n[i],
            self.C_b_n[i],
            WheelState._make([a[i] for a in self.wheels]),
            bool(self.airborne[i]),
            None if self.values is None else self.values[i],
        )

    def views(self) -> Iterator[TruthRow]:
        """Every row as a :class:`TruthRow` whose arrays are views of the columns."""
        return truth_rows_of(
            self.scalars.tolist(),
            self.v_n,
            self.C_m_n,
            self.omega_wm_m,
            self.imu_v_n,
            self.C_b_n,
            self.wheels,
            self.airborne.tolist(),
            self.values,
        )


def truth_columns(log: TruthLog) -> TruthColumns:
    """The columns of a saved truth log converted to our conventions at once (the inverse
    of :func:`truth_row_values`, row for row)."""

    def block(names: tuple[str, ...]) -> np.ndarray:
        return np.stack([log[n] for n in names], axis=1)

    wheel = {
        p: block(_wheel_cols(p))
        for p in ("wheel_omega", "load", "contact", "slip_ratio", "slip_angle", "steer")
    }
    names = ("t", "lat", "lon", "h", "imu_lat", "imu_lon", "imu_h", "side_slip_deg")
    return TruthColumns(
        block(names),
        block(("v_e", "v_n", "v_u")),
        _matrices_from_quats(block(("q_w", "q_x", "q_y", "q_z"))),
        block(("omega_x", "omega_y", "omega_z")),
        block(("imu_v_e", "imu_v_n", "imu_v_u")),
        _matrices_from_quats(block(("imu_q_w", "imu_q_x", "imu_q_y", "imu_q_z"))),
        WheelState(
            wheel["wheel_omega"],
            wheel["load"],
            wheel["contact"] > 0.5,
            wheel["slip_ratio"],
            wheel["slip_angle"],
            wheel["steer"],
        ),
        log["airborne"] > 0.5,
        log.data if log.columns == TRUTH_LOG_COLUMNS else None,
    )


def truth_rows(log: TruthLog) -> Iterator[TruthRow]:
    """The rows of a saved truth log as :class:`TruthRow` again, so a saved physics run
    can be replayed through the sensors and the aligner without PyBullet."""
    yield from truth_columns(log).rows()


def truth_log_from_npz(path: str | Path) -> TruthLog:
    """Load ``truth_physics.npz`` (columns as arrays) written by a live run.

    The columns are inflated by two threads (zlib lets go of the GIL), each straight into
    its column of one array: a 600 s drive's 240,200 rows in 0.22-0.26 s, against
    0.68-0.77 s inflated one after the other, stacked and copied into the log."""
    with np.load(path) as z:
        columns = tuple(c for c in TRUTH_LOG_COLUMNS if c in z.files)
        if "t" not in columns:
            raise LogFormatError(f"{path}: no 't' column: not a truth_physics.npz")
        n = z["t"].shape[0]
    # column-major: each column is written, and later read, as one contiguous block
    data = np.empty((n, len(columns)), order="F")
    picks = list(enumerate(columns))
    fill = functools.partial(_inflate_into, path, data)
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(fill, (picks[0::2], picks[1::2])))  # raises what a thread raised
    return TruthLog.of(columns, data)


def _inflate_into(path: str | Path, data: np.ndarray, picks: list[tuple[int, str]]) -> None:
    with np.load(path) as z:
        for i, name in picks:
            column = z[name]
            if column.shape != (data.shape[0],):
                raise LogFormatError(
                    f"{path}: column {name!r} has shape {column.shape}, expected "
                    f"({data.shape[0]},) like 't'"
                )
            data[:, i] = column
