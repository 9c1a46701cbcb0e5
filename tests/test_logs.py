"""Sensor-log format: bit-exact round trip, faulty logs reported (not crashed on),
malformed files named by file, line and column."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from align.log_writer import LogWriter, make_metadata
from align.logs import (
    TRUTH_COLUMNS,
    TRUTH_REQUIRED,
    LogFormatError,
    read_sensor_log,
)
from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.scenario import parse_scenario
from vehiclesim.sensors import SensorSuite
from vehiclesim.truth import analytic as ft
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.truth_row import sensor_log_truth_values


def _write_log(directory, duration_s=1.0, log_format="csv"):
    sc = parse_scenario(
        {
            "name": "logs",
            "duration_s": 60,
            "route": {"segments": [{"length_m": 100}]},
            "speed_profile": [{"t_s": 0, "speed_mps": 0}],
        }
    )
    s = sc.sensors
    meta = make_metadata(
        sc.name,
        s.imu.rate_hz,
        s.imu.lever_arm_m,
        s.radar.rate_hz,
        s.radar.lever_arm_m,
        s.odometer.rate_hz,
        s.baro.rate_hz,
        sc.origin.lat_deg,
        sc.origin.lon_deg,
        sc.origin.h_m,
    )
    tb = TruthBuilder(sc)
    suite = SensorSuite(sc, 3, ideal=False)
    msgs, truth = [], []
    with LogWriter(directory, meta, log_format=log_format) as w:
        for st in ft.sinusoidal().states(duration_s, sc.physics.rate_hz):
            row = tb.step(st)
            out = suite.step(st, row)
            for m in out:
                w.write(m)
            if any(isinstance(m, ImuSample) for m in out) or st.t == 0.0:
                truth.append(sensor_log_truth_values(row))
                w.write_truth(truth[-1])
            msgs.extend(out)
    return msgs, meta, np.array(truth)


def _same(a, b):
    if type(a) is not type(b) or a.t != b.t:
        return False
    if isinstance(a, ImuSample):
        return np.array_equal(a.dtheta_b, b.dtheta_b) and np.array_equal(a.dv_b, b.dv_b)
    if isinstance(a, SpeedSample):
        return a.speed == b.speed and a.source == b.source
    return a.height == b.height


@pytest.mark.parametrize("log_format", ["csv", "parquet"])
def test_round_trip_is_bit_exact(tmp_path, log_format):
    msgs, meta, truth = _write_log(tmp_path, log_format=log_format)
    assert (tmp_path / f"imu.{log_format}").exists()
    back, meta_back, truth_back = read_sensor_log(tmp_path)
    assert meta_back["issues"] == []
    assert meta_back["sensors"] == json.loads(json.dumps(meta["sensors"]))
    assert len(back) == len(msgs)
    assert all(_same(a, b) for a, b in zip(msgs, back, strict=True))
    got = np.column_stack([truth_back[c] for c in TRUTH_COLUMNS])
    nav = len(TRUTH_REQUIRED)
    assert np.array_equal(got[:, :nav], truth[:, :nav])
    # Parquet keeps the simulator's diagnostics in float32: exactly the rounded values
    diagnostics = truth[:, nav:].astype(np.float32) if log_format == "parquet" else truth[:, nav:]
    assert np.array_equal(got[:, nav:], diagnostics)
    assert np.any(diagnostics != truth[:, nav:]) == (log_format == "parquet")


def test_parquet_log_names_a_missing_column_and_a_file_that_is_not_parquet(tmp_path):
    _write_log(tmp_path, log_format="parquet")
    p = tmp_path / "imu.parquet"
    table = pq.read_table(p)
    pq.write_table(table.drop_columns(["dv_z"]), p)
    with pytest.raises(LogFormatError, match=r"imu.parquet: .*lack column\(s\) dv_z"):
        read_sensor_log(tmp_path)
    pq.write_table(table.set_column(6, "dv_z", pa.array(["x"] * table.num_rows)), p)
    with pytest.raises(LogFormatError, match="column 'dv_z' of type string"):
        read_sensor_log(tmp_path)
    p.write_bytes(b"PAR1 not really")
    with pytest.raises(LogFormatError, match="imu.parquet: cannot read it as Parquet"):
        read_sensor_log(tmp_path)


def test_parquet_log_reports_faulty_rows_like_csv(tmp_path):
    """The reader cleans a Parquet stream as it cleans a CSV one (NaN and backward rows
    dropped and reported)."""
    msgs, _, _ = _write_log(tmp_path, log_format="parquet")
    p = tmp_path / "imu.parquet"
    table = pq.read_table(p)
    cols = {c: table.column(c).to_numpy().copy() for c in table.column_names}
    cols["dv_x"][10] = np.nan
    cols["t"][20] = cols["t"][19]
    pq.write_table(pa.table(cols), p)
    back, meta, _ = read_sensor_log(tmp_path)
    kinds = sorted(i.kind for i in meta["issues"])
    assert kinds == ["duplicate", "gap", "gap", "nan"]  # each dropped row leaves a gap
    n_imu = sum(isinstance(m, ImuSample) for m in msgs)
    assert sum(isinstance(m, ImuSample) for m in back) == n_imu - 2


def _lines(path):
    return path.read_text().splitlines(keepends=True)


def test_faulty_rows_are_reported_and_dropped(tmp_path):
    _write_log(tmp_path)
    p = tmp_path / "imu.csv"
    lines = _lines(p)
    n_imu = len(lines) - 1
    lines[5] = "nan," + lines[5].split(",", 1)[1]  # line 6: NaN time
    lines[10] = lines[9]  # line 11: duplicate of line 10
    lines[20], lines[21] = lines[21], lines[20]  # line 22 now earlier than line 21
    del lines[40:45]  # a 6-interval gap before the new line 41
    p.write_text("".join(lines))
    back, meta, _ = read_sensor_log(tmp_path)
    kinds = {(i.file, i.line, i.kind) for i in meta["issues"]}
    assert ("imu.csv", 6, "nan") in kinds
    assert ("imu.csv", 11, "duplicate") in kinds
    assert ("imu.csv", 22, "out_of_order") in kinds
    assert ("imu.csv", 41, "gap") in kinds
    imu = [m for m in back if isinstance(m, ImuSample)]
    assert len(imu) == n_imu - 5 - 3  # removed lines, then the NaN, duplicate, reordered
    t = np.array([m.t for m in back])
    assert np.all(np.diff(t) >= 0)


def test_malformed_field_names_file_line_and_column(tmp_path):
    _write_log(tmp_path, 0.2)
    p = tmp_path / "radar.csv"
    lines = _lines(p)
    lines[3] = lines[3].split(",")[0] + ",fast,1\n"  # t, speed, valid
    p.write_text("".join(lines))
    with pytest.raises(LogFormatError, match=r"radar\.csv: line 4, column 2: cannot read 'fast'"):
        read_sensor_log(tmp_path)


def test_wrong_header_and_column_count(tmp_path):
    _write_log(tmp_path, 0.2)
    p = tmp_path / "baro.csv"
    p.write_text("t,h\n0,1\n")
    with pytest.raises(LogFormatError, match=r"baro\.csv: line 1: header"):
        read_sensor_log(tmp_path)
    p.write_text("t,height\n0,1\n0.1,2,3\n")
    with pytest.raises(LogFormatError, match=r"baro\.csv: line 3: 3 columns, expected 2"):
        read_sensor_log(tmp_path)


def test_truncated_last_line_and_missing_files(tmp_path):
    _write_log(tmp_path, 0.2)
    p = tmp_path / "odometer.csv"
    text = p.read_text()
    p.write_text(text + "0.3,12.")  # a writer killed mid-row
    (tmp_path / "baro.csv").unlink()
    back, meta, _ = read_sensor_log(tmp_path)
    kinds = {(i.file, i.kind) for i in meta["issues"]}
    assert ("odometer.csv", "truncated") in kinds
    assert ("baro.csv", "missing_file") in kinds
    assert not any(isinstance(m, BaroSample) for m in back)
    (tmp_path / "imu.csv").unlink()
    with pytest.raises(LogFormatError, match="imu.csv: missing"):
        read_sensor_log(tmp_path)


def test_csv_rounded_rows_are_each_value_to_its_significant_digits(tmp_path):
    """A rounded CSV (the alignment table's 12 digits) holds each value as ``{:.12g}``
    would write it, special values too; an unrounded one the shortest round trip."""
    from align.log_writer import CsvStreamWriter

    rng = np.random.default_rng(4)
    values = rng.normal(size=(50, 8)) * 10.0 ** rng.integers(-15, 15, (50, 8))
    values[0, :6] = [0.0, -0.0, np.inf, -np.inf, np.nan, 1e16]
    for digits, fmt in ((12, "{:.12g}".format), (None, repr)):
        path = tmp_path / f"rows_{digits}.csv"
        with CsvStreamWriter(path, [f"c{j}" for j in range(8)], significant_digits=digits) as w:
            w.write_row(list(values[0]))
            w.write_rows(values[1:])
        lines = path.read_text().splitlines()[1:]
        assert lines == [",".join(fmt(float(v)) for v in row) for row in values]
