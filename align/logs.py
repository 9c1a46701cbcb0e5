"""The open sensor-log format: write it while a run goes, read it back for the aligner.

A log is a folder::

    log.json      format version, scenario name, units and frames, sensor configuration
    imu.csv       t, dtheta_x, dtheta_y, dtheta_z, dv_x, dv_y, dv_z
                  increments over the interval (t_prev, t], IMU frame b (RFU), rad and m/s
    radar.csv     t, speed[, valid]  Doppler speed over ground along y_m at the radar, m/s;
                  valid 1 or 0, the radar's flag (optional: a log without it is all valid)
    odometer.csv  t, speed        speed from the driven wheels' spin, m/s
    baro.csv      t, height       barometric height above the ellipsoid, m
    truth.csv     t, lat, lon, h, v_e, v_n, v_u, q_w, q_x, q_y, q_z, side_slip_deg,
                  airborne, slip_ratio_fl, slip_ratio_fr, slip_ratio_rl, slip_ratio_rr
                  (optional; at every IMU time): geodetic position (rad, rad, m) and ENU
                  velocity (m/s) of the IMU point, q = C_b^n of the IMU, scalar first

Every CSV has one header line naming the columns; times are seconds of simulation (sensor
clock). Numbers are written with Python's shortest round-trip ``repr``, so a float64
reads back bit for bit (like ``%.17g``, only shorter).

Each stream may instead be a Parquet file of the same columns (``imu.parquet``, ...,
float64, zstd): a quarter of the CSV's size and no text formatting on the writer's side.
The reader takes ``<stream>.parquet`` where it exists, else ``<stream>.csv``.

CSV writers stream: rows are buffered and flushed about once a second of wall time, so a
killed run keeps all but its last second (a Parquet file is readable once closed). The writers
are in :mod:`align.log_writer`; this module reads. The reader never crashes on bad data:
NaN rows, out-of-order or duplicate times are dropped and reported, gaps are reported (the aligner
decides what to do); a file that cannot be parsed raises :class:`LogFormatError` naming
the file, line and column.

numpy and pyarrow only: ``align`` knows nothing of the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from align.log_metadata import (
    FORMAT_NAME,
    FORMAT_VERSION,
    LogFormatError,
    LogIssue,
    LogMetadata,
    NavInfo,
    OriginInfo,
    SensorInfo,
    check_metadata,
    load_json,
    nav_from_dict,
    nav_to_dict,
)
from align.messages import BaroSample, ImuSample, SpeedSample

__all__ = [  # the metadata's names, re-exported: a log reader's user needs them here
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "LogFormatError",
    "LogIssue",
    "LogMetadata",
    "NavInfo",
    "OriginInfo",
    "SensorInfo",
    "check_metadata",
    "nav_from_dict",
    "nav_to_dict",
]

IMU_COLUMNS = ("t", "dtheta_x", "dtheta_y", "dtheta_z", "dv_x", "dv_y", "dv_z")
SPEED_COLUMNS = ("t", "speed")
RADAR_COLUMNS = ("t", "speed", "valid")
STREAM_OPTIONAL = {"radar": ("valid",)}
"""Columns a stream may lack (read as NaN: a radar sample without a flag is valid)."""
BARO_COLUMNS = ("t", "height")
TRUTH_REQUIRED = ("t", "lat", "lon", "h", "v_e", "v_n", "v_u", "q_w", "q_x", "q_y", "q_z")
TRUTH_OPTIONAL = (
    "side_slip_deg",
    "airborne",
    "slip_ratio_fl",
    "slip_ratio_fr",
    "slip_ratio_rl",
    "slip_ratio_rr",
)
TRUTH_COLUMNS = TRUTH_REQUIRED + TRUTH_OPTIONAL
"""``truth.csv``: a navigation log's columns, then the simulator's (NaN when absent)."""
STREAMS = {
    "imu": IMU_COLUMNS,
    "radar": RADAR_COLUMNS,
    "odometer": SPEED_COLUMNS,
    "baro": BARO_COLUMNS,
}

UNITS_AND_FRAMES = {
    "time": "s, simulation time (sensor clock); increments cover (t_prev, t]",
    "imu.csv": "dtheta_* rad, dv_* m/s (integral of specific force); IMU frame b, "
    "x right, y forward, z up",
    "radar.csv": "speed m/s along the vehicle's forward axis y_m at the radar point; "
    "valid 1, or 0 when the radar had no usable return (speed then not a measurement)",
    "odometer.csv": "speed m/s from the rear wheels' spin (mean omega * radius)",
    "baro.csv": "height m above the WGS-84 ellipsoid",
    "truth.csv": "lat, lon rad (geodetic WGS-84), h m; v_e, v_n, v_u m/s ENU; "
    "q_* = C_b^n of the IMU, scalar first (Hamilton); all of the IMU point; "
    "side_slip_deg at the rear axle, + velocity left of the forward axis; "
    "airborne 1 when no wheel touches the ground",
    "frames": "n = ENU local level, b = IMU (RFU), m = vehicle (RFU, origin rear axle "
    "centre); lever arms are m-frame offsets from the rear axle centre, m",
}

# Order of the streams at equal time stamps in the merged list (a stable, documented
# order; the run pipeline hands the messages of one instant to the filter as one instant,
# aiding before the IMU step that triggers the update: vehiclesim.pipeline.sources)
_KIND_ORDER = {"imu": 0, "radar": 1, "odometer": 2, "baro": 3}

LOG_FORMATS = ("csv", "parquet")
"""File formats of a sensor log: ``<stream>.csv`` (text, streamed) or ``<stream>.parquet``."""


def _scan_for_error(path: Path, n_cols: int) -> None:
    """Find the first unparsable field and raise a LogFormatError naming it."""
    with open(path, encoding="ascii", errors="replace") as f:
        f.readline()
        for lineno, line in enumerate(f, start=2):
            if not line.strip():
                continue  # blank line (e.g. a truncated last line) is not a format error
            fields = line.rstrip("\r\n").split(",")
            if len(fields) != n_cols:
                raise LogFormatError(
                    f"{path}: line {lineno}: {len(fields)} columns, expected {n_cols}"
                )
            for col, field in enumerate(fields, start=1):
                try:
                    float(field)
                except ValueError:
                    raise LogFormatError(
                        f"{path}: line {lineno}, column {col}: cannot read {field!r} as a number"
                    ) from None
    raise LogFormatError(f"{path}: cannot parse (no single bad field found)")


def read_csv(
    path: str | Path,
    columns: Sequence[str],
    issues: list[LogIssue] | None = None,
    optional: Sequence[str] = (),
) -> np.ndarray:
    """Read a log CSV; returns a (rows, len(columns)) float array in the order of
    ``columns``.

    The header must name every column of ``columns`` that is not in ``optional``; it may
    order them freely and carry more (ignored). A missing optional column reads as NaN.
    Raises :class:`LogFormatError` (file, line, column) for a missing column, a field that
    is not a number, or a path that is not a readable text file. An unterminated last
    line (a writer killed mid-row) is dropped and reported in ``issues`` as "truncated".
    """
    path = Path(path)
    columns = tuple(columns)
    header, text = _read_text(path)
    got = [c.strip() for c in header.rstrip("\r\n").split(",")]
    missing = [c for c in columns if c not in got and c not in optional]
    if missing:
        raise LogFormatError(
            f"{path}: line 1: header {','.join(got)!r} lacks column(s) {', '.join(missing)} "
            f"(expected {','.join(columns)})"
        )
    if text and not text.endswith("\n"):
        # a writer killed mid-row leaves an unterminated last line: drop it
        cut = text.rfind("\n") + 1
        if issues is not None:
            issues.append(
                LogIssue(
                    path.name,
                    text.count("\n") + 2,
                    "truncated",
                    f"unterminated last line {text[cut:][:40]!r} dropped",
                )
            )
        text = text[:cut]
    if not text.strip():
        return np.empty((0, len(columns)))
    try:
        data = np.loadtxt(text.splitlines(), delimiter=",", dtype=float, ndmin=2)
    except ValueError:
        _scan_for_error(path, len(got))
        raise  # unreachable: _scan_for_error always raises
    if data.shape[1] != len(got):
        _scan_for_error(path, len(got))
    out = np.full((data.shape[0], len(columns)), np.nan)
    for j, c in enumerate(columns):
        if c in got:
            out[:, j] = data[:, got.index(c)]
    return out


def _read_text(path: Path) -> tuple[str, str]:
    """(header line, rest) of a text file, or a LogFormatError saying why not."""
    if path.is_dir():
        raise LogFormatError(f"{path}: a folder, expected a CSV file")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise LogFormatError(f"{path}: cannot read it ({err.strerror})") from None
    if b"\0" in raw[:4096]:
        raise LogFormatError(f"{path}: binary data (NUL bytes), expected CSV text")
    try:
        content = raw.decode("ascii")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise LogFormatError(f"{path}: line {line}: byte {err.start} is not ASCII text") from None
    if not content.strip():
        raise LogFormatError(f"{path}: empty file, expected a header line")
    header, _, rest = content.partition("\n")
    return header, rest


def clean_series(
    data: np.ndarray,
    file: str,
    rate_hz: float | None,
    issues: list[LogIssue],
    n_required: int | None = None,
) -> np.ndarray:
    """Drop NaN / non-finite rows and rows whose time does not increase; report gaps.

    ``data``: (rows, cols) with the time in column 0; ``rate_hz``: nominal rate, gaps are
    intervals longer than 1.5 nominal periods (or 1.5 median intervals when None).
    Only the first ``n_required`` columns must be finite (all when None). Line numbers in
    the issues count the header as line 1.
    """
    if data.shape[0] == 0:
        return data
    finite = np.isfinite(data[:, :n_required]).all(axis=1)
    for i in np.flatnonzero(~finite)[:50]:
        cols = [int(j) + 1 for j in np.flatnonzero(~np.isfinite(data[i, :n_required]))]
        issues.append(LogIssue(file, int(i) + 2, "nan", f"non-finite value in column(s) {cols}"))
    n_bad = int((~finite).sum())
    if n_bad > 50:
        issues.append(LogIssue(file, 0, "nan", f"{n_bad} non-finite rows in all"))
    idx = np.flatnonzero(finite)
    t = data[idx, 0]
    # keep a row only if its time is later than every kept row before it
    keep = np.ones(t.size, dtype=bool)
    running = np.maximum.accumulate(t)
    keep[1:] = t[1:] > running[:-1]
    for j in np.flatnonzero(~keep)[:50]:
        prev = running[j - 1]
        kind = "duplicate" if t[j] == prev else "out_of_order"
        issues.append(
            LogIssue(
                file,
                int(idx[j]) + 2,
                kind,
                f"t = {float(t[j])!r} after t = {float(prev)!r}; dropped",
            )
        )
    if (~keep).sum() > 50:
        issues.append(LogIssue(file, 0, "out_of_order", f"{int((~keep).sum())} rows dropped"))
    idx = idx[keep]
    out = data[idx]
    if out.shape[0] > 1:
        dts = np.diff(out[:, 0])
        nominal = 1.0 / rate_hz if rate_hz else float(np.median(dts))
        for j in np.flatnonzero(dts > 1.5 * nominal)[:50]:
            issues.append(
                LogIssue(
                    file,
                    int(idx[j + 1]) + 2,
                    "gap",
                    f"{dts[j]:.6g} s between t = {float(out[j, 0])!r} and t = "
                    f"{float(out[j + 1, 0])!r} "
                    f"(nominal {nominal:.6g} s)",
                )
            )
    return out


def read_parquet(
    path: str | Path, columns: Sequence[str], optional: Sequence[str] = ()
) -> np.ndarray:
    """Read a log Parquet file (:class:`ParquetStreamWriter`); returns a (rows,
    len(columns)) float array in the order of ``columns``, like :func:`read_csv` (extra
    columns ignored, a missing optional column NaN). Raises :class:`LogFormatError` for
    a missing column, a column that is not numeric, or a file that is not Parquet."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        raise LogFormatError(f"{path}: cannot read it as Parquet ({err})") from None
    got = table.column_names
    missing = [c for c in columns if c not in got and c not in optional]
    if missing:
        raise LogFormatError(
            f"{path}: columns {','.join(got)!r} lack column(s) {', '.join(missing)} "
            f"(expected {','.join(columns)})"
        )
    out = np.full((table.num_rows, len(columns)), np.nan)
    for j, c in enumerate(columns):
        if c not in got:
            continue
        try:
            out[:, j] = table.column(c).to_numpy().astype(float)
        except (TypeError, ValueError, pa.ArrowException):
            raise LogFormatError(
                f"{path}: column {c!r} of type {table.schema.field(c).type}: expected numbers"
            ) from None
    return out


def stream_path(directory: Path, kind: str) -> Path:
    """The file of a stream (``imu``, ..., ``truth``) in a log folder: ``<kind>.parquet``
    when it exists, else ``<kind>.csv`` (also when neither does, for the message)."""
    parquet = directory / f"{kind}.parquet"
    return parquet if parquet.exists() else directory / f"{kind}.csv"


def read_table(
    path: Path,
    columns: Sequence[str],
    issues: list[LogIssue] | None = None,
    optional: Sequence[str] = (),
) -> np.ndarray:
    """:func:`read_parquet` or :func:`read_csv`, by the file's suffix."""
    if path.suffix == ".parquet":
        return read_parquet(path, columns, optional)
    return read_csv(path, columns, issues, optional)


def read_sensor_log(
    directory: str | Path,
) -> tuple[list[ImuSample | SpeedSample | BaroSample], LogMetadata, dict[str, np.ndarray] | None]:
    """Read a log folder.

    Returns ``(messages, metadata, truth)``:

    messages : all sensor messages merged in time order (at equal times IMU first, then
               radar, odometer, baro); ``SpeedSample.source`` says radar or odometer
    metadata : the ``log.json`` dict (checked by :func:`check_metadata`; without a
               ``log.json``, defaults: rates from the time stamps, the origin from the
               first truth row) plus ``metadata["issues"]``, a list of :class:`LogIssue`
               (NaN rows, out-of-order or duplicate times, gaps, missing files)
    truth    : ``{column: ndarray}`` from ``truth.csv`` (cleaned the same way; the
               navigation columns are required, the slip columns optional), or None

    Raises :class:`LogFormatError`, naming the file and the line or field, if the folder
    or ``imu.csv`` is missing, ``log.json`` is not valid or a file is malformed.
    """
    d = Path(directory)
    if not d.is_dir():
        raise LogFormatError(f"{d}: not a folder (a sensor log is a folder of CSV files)")
    issues: list[LogIssue] = []
    meta_path = d / "log.json"
    if meta_path.exists():
        meta = check_metadata(load_json(meta_path), meta_path)
    else:
        issues.append(
            LogIssue(
                "log.json",
                0,
                "missing_file",
                "no metadata: rates from the time stamps, filter defaults",
            )
        )
        meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "sensors": {}}
    sensors = meta["sensors"]
    arrays: dict[str, np.ndarray] = {}
    for kind, cols in STREAMS.items():
        path = stream_path(d, kind)
        if not path.exists():
            if kind == "imu":
                raise LogFormatError(f"{path}: missing; a log needs IMU data")
            issues.append(LogIssue(path.name, 0, "missing_file", "no such file"))
            continue
        rate = sensors.get(kind, {}).get("rate_hz")
        optional = STREAM_OPTIONAL.get(kind, ())
        arrays[kind] = clean_series(
            read_table(path, cols, issues, optional),
            path.name,
            rate,
            issues,
            n_required=len(cols) - len(optional),
        )
        if arrays[kind].shape[0] == 0:
            issues.append(LogIssue(path.name, 0, "empty", "no usable rows"))
    if arrays["imu"].shape[0] < 2:
        raise LogFormatError(
            f"{stream_path(d, 'imu')}: {arrays['imu'].shape[0]} usable rows; a log needs IMU data"
        )
    for kind, a in arrays.items():
        if kind in sensors or a.shape[0] < 2:
            continue
        sensors[kind] = {"rate_hz": float(1.0 / np.median(np.diff(a[:, 0])))}
    messages = _merged_messages(arrays)
    truth = None
    tpath = stream_path(d, "truth")
    if tpath.exists():
        imu_rate = sensors.get("imu", {}).get("rate_hz")
        t_arr = clean_series(
            read_table(tpath, TRUTH_COLUMNS, issues, optional=TRUTH_OPTIONAL),
            tpath.name,
            imu_rate,
            issues,
            n_required=len(TRUTH_REQUIRED),
        )
        truth = {c: t_arr[:, j].copy() for j, c in enumerate(TRUTH_COLUMNS)}
        if "origin" not in meta and t_arr.shape[0]:
            lat, lon, h = (float(t_arr[0, j]) for j in (1, 2, 3))
            meta["origin"] = {"lat_deg": math.degrees(lat), "lon_deg": math.degrees(lon), "h_m": h}
    meta["issues"] = issues
    return messages, meta, truth


def _merged_messages(arrays: dict[str, np.ndarray]) -> list[ImuSample | SpeedSample | BaroSample]:
    """All streams' rows as messages, sorted by (t, stream order), stable."""
    ts, kinds, rows = [], [], []
    for kind, a in arrays.items():
        ts.append(a[:, 0])
        kinds.append(np.full(a.shape[0], _KIND_ORDER[kind]))
        rows.append(np.arange(a.shape[0]))
    order = np.lexsort((np.concatenate(kinds), np.concatenate(ts)))
    k_all, r_all = np.concatenate(kinds), np.concatenate(rows)
    names = {v: k for k, v in _KIND_ORDER.items()}
    lists = {k: a.tolist() for k, a in arrays.items()}
    imu_a = arrays["imu"]
    messages: list[ImuSample | SpeedSample | BaroSample] = []
    for i in order.tolist():
        kind = names[int(k_all[i])]
        r = int(r_all[i])
        row = lists[kind][r]
        if kind == "imu":
            messages.append(ImuSample(row[0], imu_a[r, 1:4].copy(), imu_a[r, 4:7].copy()))
        elif kind == "baro":
            messages.append(BaroSample(row[0], row[1]))
        elif kind == "radar":
            messages.append(SpeedSample(row[0], row[1], kind, row[2] != 0.0))
        else:
            messages.append(SpeedSample(row[0], row[1], kind))
    return messages
