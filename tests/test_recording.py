"""The Rerun recording: written with the Recorder API, read back with the Rerun SDK."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rrc

from vehiclesim.output import paths as P
from vehiclesim.output import recording as R

ROOT = Path(__file__).resolve().parent.parent


def _store(path: Path) -> rrc.ChunkStore:
    return rrc.RrdReader(path).stream().collect()


def _times_s(store: rrc.ChunkStore, entity: str) -> np.ndarray:
    """sim_time values (s) of the rows where ``entity`` has a scalar."""
    col = f"/{entity}:Scalars:scalars"
    table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
    keep = pa.compute.is_valid(table[col])
    t = table.filter(keep)["sim_time"].cast(pa.int64()).to_numpy()
    return t * 1e-9


def _entities(store: rrc.ChunkStore) -> set[str]:
    return {line.split()[0] for line in store.summary().splitlines() if line.strip()}


def _write_synthetic(path: Path, n: int, dt: float) -> dict[str, int]:
    """A small run: terrain, car, n steps of scalars/poses/paths, a few events."""
    rng = np.random.default_rng(7)
    expected: dict[str, int] = {}
    with R.Recorder(path, "test_recording", send_interval_s=0.05, path_segment_s=5.0) as rec:
        g = np.stack(np.meshgrid(np.arange(8.0), np.arange(8.0)), -1).reshape(-1, 2) * 10
        vertices = np.c_[g, rng.normal(0, 0.1, len(g))]
        faces = np.array(
            [(i * 8 + j, i * 8 + j + 1, i * 8 + j + 8) for i in range(7) for j in range(7)]
        )
        colors = np.full((len(vertices), 3), 100, np.uint8)
        rec.log_static_terrain(vertices, faces, colors)
        rec.log_car_box(np.array([0.9, 2.3, 0.7]), center_m=np.array([0.0, 1.4, 0.7]))
        err = P.misalignment_error("east")
        bound = P.misalignment_bound("east", "plus")
        alpha_true = P.truth(P.INSTALLATION, "x")
        for k in range(n):
            t = k * dt
            rec.log_scalars(
                t,
                {
                    err: float(rng.normal()),
                    bound: 3.0,
                    # No truth for the first 10 rows: those must not appear as values.
                    alpha_true: np.nan if k < 10 else 3.0,
                },
            )
            rec.log_pose(t, np.array([0.0, 10.0 * t, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
            for name in P.PATH_NAMES:
                rec.log_path_point(t, name, np.array([0.0, 10.0 * t, 0.0]))
            if k % 100 == 0:
                rec.log_event(t, f"event at step {k}", "WARN")
        expected = {err: n, bound: n, alpha_true: n - 10}
    return expected


def test_recording_reads_back_with_entities_and_row_counts(tmp_path: Path) -> None:
    path = tmp_path / "recording.rrd"
    n, dt = 400, 0.1
    expected = _write_synthetic(path, n, dt)
    store = _store(path)
    ents = _entities(store)
    assert f"/{P.TERRAIN}/tile_000" in ents
    assert f"/{P.CAR}" in ents and f"/{P.CAR_BODY}" in ents
    assert f"/{P.EVENTS}" in ents
    for entity, rows in expected.items():
        t = _times_s(store, entity)
        assert len(t) == rows, entity
        # sim_time is stored in ns: 1 ns tolerance per value.
        assert np.allclose(t, np.arange(n - rows, n) * dt, atol=1e-9)
    # Path segments: a new one every 5 s of simulated time, 40 s in all -> 8.
    segs = [e for e in ents if e.startswith(f"/{P.PATHS}/truth/")]
    assert len(segs) == 8
    # Poses: one row per step on the car transform.
    table = store.reader(index="sim_time", contents=f"/{P.CAR}").to_arrow_table()
    tr = table[f"/{P.CAR}:Transform3D:translation"]
    assert pa.compute.sum(pa.compute.is_valid(tr)).as_py() == n
    # Quaternions go to Rerun as x, y, z, w: the identity [1, 0, 0, 0] becomes [0, 0, 0, 1].
    q = table[f"/{P.CAR}:Transform3D:quaternion"].drop_null()[0].as_py()[0]
    assert q == [0.0, 0.0, 0.0, 1.0]
    assert len(rrc.RrdReader(path).blueprints()) == 1


def test_close_is_idempotent_and_runs_on_exceptions(tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    rec = R.Recorder(path, "test_recording", send_interval_s=100.0)
    with pytest.raises(RuntimeError), rec:
        rec.log_scalars(0.5, {P.misalignment_error("up"): 1.0})
        raise RuntimeError("boom")
    assert rec.closed
    rec.close()
    # The buffered value (never sent by the timer: interval 100 s) was sent by close().
    assert len(_times_s(_store(path), P.misalignment_error("up"))) == 1


def test_every_series_in_the_blueprint_is_styled() -> None:
    # Each styled series belongs to a plot group the blueprint shows.
    groups = (
        P.MISALIGNMENT,
        P.INSTALLATION,
        P.RADAR_SCALE,
        P.GYRO_DRIFT,
        P.ACCEL_BIAS,
        P.SPEED,
        P.HEIGHT,
        P.WHEEL_SLIP,
        P.SIDE_SLIP,
        P.REJECTED,
        P.IMU_RATE,
        P.IMU_FORCE,
        P.TEST_RATIO,
        P.VIBRATION,
    )
    for entity in R.SERIES:
        assert entity.startswith(groups), entity
    assert R.default_blueprint() is not None


_WRITER = textwrap.dedent(
    """
    import sys, time
    from vehiclesim.output import paths as P, recording as R
    rec = R.Recorder(sys.argv[1], "killed", send_interval_s=0.2)
    t, sent = 0.0, 0
    while True:  # 100 Hz of simulated time; killed from outside
        rec.log_scalars(t, {P.misalignment_error("north"): t})
        if rec.rows_sent != sent:  # the timer just sent and flushed everything up to t
            sent = rec.rows_sent
            print(f"{t:.2f}", flush=True)
        t += 0.01
        time.sleep(0.001)
    """
)


@pytest.mark.slow
def test_killed_run_leaves_a_readable_recording(tmp_path: Path) -> None:
    path = tmp_path / "killed.rrd"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    flushes: list[float] = []
    try:
        deadline = time.monotonic() + 30.0
        while len(flushes) < 8 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            flushes.append(float(line))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(flushes) == 8, "writer did not get going"
    with pytest.warns(Warning, match="no footer"):  # killed: no footer, still readable
        store = _store(path)
    t = _times_s(store, P.misalignment_error("north"))
    # Everything flushed before the kill is in the file (at most what was logged after
    # the last flush, one send interval of wall time, is lost).
    assert t.max() >= flushes[-1] - 1e-6
    # Rows are contiguous at 100 Hz from 0: nothing in the middle was lost.
    assert t[0] == 0.0
    assert np.allclose(np.diff(t), 0.01, atol=1e-6)
