"""Writing the sensor-log format of :mod:`align.logs` while a run goes.

CSV streams are buffered and flushed about once a second of wall time, so a killed run
keeps all but its last second; Parquet streams are written in columnar blocks and are
readable once closed. Numbers go out with Python's shortest round-trip ``repr``, so a
float64 reads back bit for bit; in Parquet the simulator's truth diagnostics (side slip,
airborne, wheel slip ratios: :data:`align.logs.TRUTH_OPTIONAL`) are float32.
"""

from __future__ import annotations

import json
import time
from collections.abc import Collection, Iterable, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from align.log_metadata import FORMAT_NAME, FORMAT_VERSION, LogMetadata
from align.logs import LOG_FORMATS, STREAMS, TRUTH_COLUMNS, TRUTH_OPTIONAL, UNITS_AND_FRAMES
from align.messages import BaroSample, ImuSample, SpeedSample


def format_row(values: Iterable[float]) -> str:
    """One CSV line (no newline) with shortest round-trip float formatting."""
    return ",".join([repr(float(v)) for v in values])


class CsvStreamWriter:
    """Append rows to a CSV file, flushing to disk about every ``flush_interval_s``.

    Rows are kept as formatted strings and written in one go at each flush, so the
    per-row cost is the formatting only. Numbers are the shortest round-trip ``repr``
    (bit for bit) or, with ``significant_digits``, rounded to that many (a table a
    person reads: 12 digits are a third less text and far below any effect in it).
    """

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str],
        flush_interval_s: float = 1.0,
        significant_digits: int | None = None,
    ) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._n_cols = len(self.columns)
        # rounded: one %-format of a whole row, a third faster than value by value
        digits = significant_digits
        self._row_format = None if digits is None else ",".join([f"%.{digits}g"] * self._n_cols)
        self._file = open(self.path, "w", encoding="ascii", newline="\n")  # noqa: SIM115
        self._file.write(",".join(self.columns) + "\n")
        self._file.flush()
        self._pending: list[str] = []
        self._interval = float(flush_interval_s)
        self._last_flush = time.monotonic()
        self.rows_written = 0

    def write_row(self, values: Sequence[float]) -> None:
        """Append one row (len == number of columns)."""
        if len(values) != self._n_cols:
            raise ValueError(
                f"{self.path.name}: row has {len(values)} values, expected {self._n_cols}"
            )
        self._pending.append(self._line(values))
        self.rows_written += 1
        if time.monotonic() - self._last_flush >= self._interval:
            self.flush()

    def write_rows(self, rows: np.ndarray) -> None:
        """Append rows of a (k, n_cols) array."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self._n_cols:
            raise ValueError(f"{self.path.name}: rows of shape {rows.shape}")
        self._pending.extend(map(self._line, rows.tolist()))
        self.rows_written += rows.shape[0]
        if time.monotonic() - self._last_flush >= self._interval:
            self.flush()

    def _line(self, values: Iterable[float]) -> str:
        if self._row_format is None:
            return format_row(values)
        return self._row_format % tuple(map(float, values))

    def flush(self) -> None:
        if self._pending:
            self._file.write("\n".join(self._pending) + "\n")
            self._pending.clear()
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ParquetStreamWriter:
    """Append rows to a Parquet file in columnar blocks (float64 columns).

    Rows go into a preallocated (``block_rows``, n_cols) array; a full block, or the
    first row after ``flush_interval_s`` of wall time, becomes one row group (zstd,
    byte-stream-split floats: about 70 % of the raw size, written by pyarrow's C++
    outside the interpreter). Columns named in ``single_precision`` are stored as
    float32 (diagnostics a person reads, never integrated: half the bytes). The file is
    readable once closed: a killed run loses its Parquet logs (CSV streams keep all but
    their last second).
    """

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str],
        flush_interval_s: float = 1.0,
        block_rows: int = 65536,
        single_precision: Collection[str] = (),
    ) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._n_cols = len(self.columns)
        unknown = set(single_precision) - set(self.columns)
        if unknown:
            raise ValueError(f"{self.path.name}: no column(s) {sorted(unknown)}")
        self._types = [pa.float32() if c in single_precision else pa.float64() for c in columns]
        schema = pa.schema(list(zip(self.columns, self._types, strict=True)))
        self._file = pq.ParquetWriter(
            self.path,
            schema,
            compression="zstd",
            use_dictionary=False,
            use_byte_stream_split=True,
            write_statistics=False,
        )
        self._block = np.empty((int(block_rows), self._n_cols))
        self._n = 0
        self._interval = float(flush_interval_s)
        self._last_flush = time.monotonic()
        self.rows_written = 0

    def write_row(self, values: Sequence[float]) -> None:
        """Append one row (len == number of columns)."""
        if len(values) != self._n_cols:
            raise ValueError(
                f"{self.path.name}: row has {len(values)} values, expected {self._n_cols}"
            )
        self._block[self._n] = values
        self._n += 1
        self.rows_written += 1
        if self._n == self._block.shape[0] or (
            self._n % 256 == 0 and time.monotonic() - self._last_flush >= self._interval
        ):
            self.flush()

    def write_rows(self, rows: np.ndarray) -> None:
        """Append rows of a (k, n_cols) array."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self._n_cols:
            raise ValueError(f"{self.path.name}: rows of shape {rows.shape}")
        self.flush()
        self._write_block(rows)
        self.rows_written += rows.shape[0]

    def _write_block(self, block: np.ndarray) -> None:
        if block.shape[0]:
            arrays = [
                pa.array(np.ascontiguousarray(block[:, j]), type=typ)
                for j, typ in enumerate(self._types)
            ]
            self._file.write_table(pa.Table.from_arrays(arrays, names=list(self.columns)))

    def flush(self) -> None:
        self._write_block(self._block[: self._n])
        self._n = 0
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._file is not None:
            self.flush()
            self._file.close()
            self._file = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_STREAM_WRITERS = {"csv": CsvStreamWriter, "parquet": ParquetStreamWriter}


def make_metadata(
    scenario_name: str,
    imu_rate_hz: float,
    imu_lever_arm_m: Sequence[float],
    radar_rate_hz: float,
    radar_lever_arm_m: Sequence[float],
    odometer_rate_hz: float,
    baro_rate_hz: float,
    origin_lat_deg: float | None = None,
    origin_lon_deg: float | None = None,
    origin_h_m: float | None = None,
    **extra: Any,
) -> LogMetadata:
    """The ``log.json`` content: what the aligner needs besides the samples.

    Lever arms are m-frame offsets from the rear axle centre, m. The origin (approximate
    start position, deg and m) stands for an external position fix.
    """
    meta: LogMetadata = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "scenario": scenario_name,
        "units_and_frames": UNITS_AND_FRAMES,
        "columns": {f"{k}.csv": list(v) for k, v in STREAMS.items()}
        | {"truth.csv": list(TRUTH_COLUMNS)},
        "sensors": {
            "imu": {"rate_hz": imu_rate_hz, "lever_arm_m": list(map(float, imu_lever_arm_m))},
            "radar": {"rate_hz": radar_rate_hz, "lever_arm_m": list(map(float, radar_lever_arm_m))},
            "odometer": {"rate_hz": odometer_rate_hz},
            "baro": {"rate_hz": baro_rate_hz},
        },
    }
    if origin_lat_deg is not None:
        meta["origin"] = {"lat_deg": origin_lat_deg, "lon_deg": origin_lon_deg, "h_m": origin_h_m}
    meta.update(extra)
    return meta


class LogWriter:
    """Stream a sensor log into ``directory`` (created if needed).

    ``metadata``: the ``log.json`` dict (see :func:`make_metadata`), written at once.
    Feed messages with :meth:`write` (or the typed methods) and truth rows with
    :meth:`write_truth`; call :meth:`close` at the end (or use it as a context manager).
    ``log_format``: one of :data:`LOG_FORMATS` (``imu.csv`` or ``imu.parquet``, ...; the
    same columns either way).
    """

    def __init__(
        self,
        directory: str | Path,
        metadata: LogMetadata,
        with_truth: bool = True,
        flush_interval_s: float = 1.0,
        log_format: str = "csv",
    ) -> None:
        if log_format not in LOG_FORMATS:
            raise ValueError(f"log format {log_format!r}: expected one of {LOG_FORMATS}")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        (self.directory / "log.json").write_text(
            json.dumps(metadata, indent=2, allow_nan=False) + "\n"
        )
        writer = _STREAM_WRITERS[log_format]
        self._w = {
            k: writer(self.directory / f"{k}.{log_format}", cols, flush_interval_s)
            for k, cols in STREAMS.items()
        }
        # Parquet keeps the simulator's diagnostics in float32; CSV writes every column
        diagnostics = {"single_precision": TRUTH_OPTIONAL} if log_format == "parquet" else {}
        self._truth = (
            writer(
                self.directory / f"truth.{log_format}",
                TRUTH_COLUMNS,
                flush_interval_s,
                **diagnostics,
            )
            if with_truth
            else None
        )

    def write_imu(self, s: ImuSample) -> None:
        d, v = s.dtheta_b, s.dv_b
        self._w["imu"].write_row((s.t, d[0], d[1], d[2], v[0], v[1], v[2]))

    def write_speed(self, s: SpeedSample) -> None:
        if s.source not in ("radar", "odometer"):
            raise ValueError(f"unknown speed source {s.source!r}")
        if s.source == "radar":
            self._w["radar"].write_row((s.t, s.speed, 1.0 if s.valid else 0.0))
        else:
            self._w["odometer"].write_row((s.t, s.speed))

    def write_baro(self, s: BaroSample) -> None:
        self._w["baro"].write_row((s.t, s.height))

    def write(self, msg: ImuSample | SpeedSample | BaroSample) -> None:
        """Write any sensor message to its file."""
        if isinstance(msg, ImuSample):
            self.write_imu(msg)
        elif isinstance(msg, SpeedSample):
            self.write_speed(msg)
        elif isinstance(msg, BaroSample):
            self.write_baro(msg)
        else:
            raise TypeError(f"not a sensor message: {type(msg).__name__}")

    def write_truth(self, values: Sequence[float]) -> None:
        """One truth row in the order of :data:`TRUTH_COLUMNS`."""
        if self._truth is None:
            raise RuntimeError("LogWriter was opened with with_truth=False")
        self._truth.write_row(values)

    def flush(self) -> None:
        for w in self._w.values():
            w.flush()
        if self._truth is not None:
            self._truth.flush()

    def close(self) -> None:
        for w in self._w.values():
            w.close()
        if self._truth is not None:
            self._truth.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
