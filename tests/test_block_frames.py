"""The block-wise sensor path of a replay equals stepping the sensors, bit for bit.

A replay of a saved physics truth (no recording) runs the virtual sensors a block at a
time (:func:`vehiclesim.pipeline.sensing.block_frames`): the IMU's intervals in one
compiled pass, the sample-and-hold sensors on their own rows. These tests drive a real
PyBullet car for a few seconds, save its truth, and compare every frame that carries a
message with what :func:`~vehiclesim.pipeline.sensing.sensed_frames` makes of the same
rows, with sensor errors, with injected faults (whose draws interleave with the radar's)
and with ideal sensors.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from same_results import assert_same_results

from align.aligner_config import AlignerConfig
from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.pipeline import run_scenario
from vehiclesim.pipeline.frames import Frame, FrameBlock, frames_of
from vehiclesim.pipeline.loop import Lane, drive_lanes
from vehiclesim.pipeline.sensing import block_frames, sensed_frames
from vehiclesim.pipeline.session import AlignmentSession, KnownStart
from vehiclesim.pipeline.sources import BLOCK_FRAMES, SavedTruthSource
from vehiclesim.scenario import Scenario, load_scenario, with_overrides
from vehiclesim.sensors.base import DecimatingSensor
from vehiclesim.sensors.imu_errors import NormalStream
from vehiclesim.sensors.suite import SensorSuite

DURATION_S = 6.0
FAULTS = {
    "faults.radar_outliers": {"rate_per_s": 2.0, "times_s": [2.0], "magnitude_mps": 2.0},
    "faults.imu_gaps": [{"t_s": 3.0, "duration_s": 0.2}],
    "faults.baro_gaps": [{"t_s": 4.0, "duration_s": 0.5}],
}


def _scenario(**changes: object) -> Scenario:
    return with_overrides(load_scenario("smoke"), duration_s=DURATION_S, **changes)


@pytest.fixture(scope="module")
def saved_truth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("drive")
    run_scenario(_scenario(), seed=2, out_dir=out, record=False, sensor_logs=None)
    return out / "truth_physics.npz"


def _origin(sc: Scenario) -> tuple[float, float, float]:
    o = sc.origin
    return math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m


def _both(sc: Scenario, npz: Path, seed: int) -> tuple[list[Frame], list[Frame]]:
    """The frames with messages of stepping and the last step's, and the block path's,
    from fresh suites."""
    source = SavedTruthSource(npz, _origin(sc))
    frames = list(sensed_frames(source.steps(), SensorSuite(sc, seed), _origin(sc)))
    stepped = [f for f in frames[:-1] if f.messages] + frames[-1:]
    return stepped, list(frames_of(block_frames(source.truth, SensorSuite(sc, seed), _origin(sc))))


def _same_message(a: object, b: object) -> None:
    assert type(a) is type(b)
    if isinstance(a, ImuSample):
        assert a.t == b.t  # type: ignore[attr-defined]
        assert np.array_equal(a.dtheta_b, b.dtheta_b)  # type: ignore[attr-defined]
        assert np.array_equal(a.dv_b, b.dv_b)  # type: ignore[attr-defined]
    else:
        assert isinstance(a, SpeedSample | BaroSample)
        assert dataclasses.astuple(a) == dataclasses.astuple(b)  # type: ignore[arg-type]


def _same_fields(a: object, b: object) -> None:
    """Every field of two dataclasses (nested ones field by field) equal and of one type,
    arrays of one dtype too."""
    for f in dataclasses.fields(a):  # type: ignore[arg-type]
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert type(x) is type(y), f.name
        if dataclasses.is_dataclass(x):
            _same_fields(x, y)
        else:
            assert np.array_equal(x, y), f.name
            assert np.asarray(x).dtype == np.asarray(y).dtype, f.name


def _same_frames(stepped: list[Frame], block: list[Frame]) -> None:
    assert len(block) == len(stepped) > 0
    for s, b in zip(stepped, block, strict=True):
        assert b.t == s.t
        assert len(b.messages) == len(s.messages)
        for ms, mb in zip(s.messages, b.messages, strict=True):
            _same_message(ms, mb)
        ts, tb = s.truth, b.truth
        assert ts is not None and tb is not None and ts.row is not None and tb.row is not None
        assert np.array_equal(tb.C_b_n, ts.C_b_n)
        assert np.array_equal(tb.imu_w, ts.imu_w)
        assert np.array_equal(tb.car_w, ts.car_w)  # type: ignore[arg-type]
        assert np.array_equal(tb.C_m_w, ts.C_m_w)  # type: ignore[arg-type]
        _same_fields(ts.row, tb.row)
        assert tb.baro_bias_true == ts.baro_bias_true
        assert tb.scale_factors_true == ts.scale_factors_true


@pytest.mark.slow
def test_block_frames_equal_stepping_with_sensor_errors(saved_truth: Path) -> None:
    stepped, block = _both(_scenario(), saved_truth, seed=7)
    _same_frames(stepped, block)
    kinds = {type(m) for f in block for m in f.messages}
    assert kinds == {ImuSample, SpeedSample, BaroSample}
    # row 0 (the first samples of the sample-and-hold sensors), then every second row
    # (the IMU at 200 of 400 Hz; the others' rows fall on the IMU's), and the last row
    n = len(SavedTruthSource(saved_truth, _origin(_scenario())).truth)
    assert len(block) == 1 + (n - 1) // 2 + (n - 1) % 2


@pytest.mark.slow
def test_block_frames_make_a_frame_s_truth_only_when_it_is_read(saved_truth: Path) -> None:
    # the sinks read the truth of 10 frames a second out of 200: a frame carries the
    # function that makes it, called on the first read
    sc = _scenario()
    source = SavedTruthSource(saved_truth, _origin(sc))
    block = list(frames_of(block_frames(source.truth, SensorSuite(sc, 7), _origin(sc))))
    assert all(callable(f.truth_source) for f in block)
    for f in block[:50]:
        truth = f.truth
        assert truth is not None and f.truth is truth and f.truth_source is truth  # once
        assert truth.row is not None and truth.row.t == f.t
        assert np.array_equal(truth.row.C_b_n, truth.C_b_n)


@pytest.mark.slow
def test_block_frames_equal_stepping_with_faults(saved_truth: Path) -> None:
    sc = _scenario(**FAULTS)
    stepped, block = _both(sc, saved_truth, seed=8)
    _same_frames(stepped, block)
    n_imu = sum(isinstance(m, ImuSample) for f in block for m in f.messages)
    n = len(SavedTruthSource(saved_truth, _origin(sc)).truth)
    assert n_imu == (n - 1) // 2 - 40  # the 0.2 s gap took its 40 samples
    radar = [m.speed for f in block for m in f.messages if getattr(m, "source", "") == "radar"]
    assert len(radar) > 0


@pytest.mark.slow
def test_block_frames_equal_stepping_with_ideal_sensors(saved_truth: Path) -> None:
    stepped, block = _both(_scenario(**{"sensors.ideal": True}), saved_truth, seed=9)
    _same_frames(stepped, block)


@pytest.mark.slow
def test_an_imu_goes_on_across_blocks_and_steps_as_stepping_every_row(saved_truth: Path) -> None:
    """block() leaves the IMU mid-interval on the last row, and a block after a block or
    after steps goes on from there (a live run's blocks): blocks, then steps, then
    blocks again give what stepping every row gives, bit for bit."""
    sc = _scenario()
    truth = SavedTruthSource(saved_truth, _origin(sc)).truth
    rows = list(truth.rows())
    cuts = [0, 1001, 1500, 1777, 2301, len(rows)]  # odd: blocks end inside IMU intervals
    whole = SensorSuite(sc, 3).imu
    expected = [m for m in (whole.step(r) for r in rows) if m is not None]
    imu = SensorSuite(sc, 3).imu
    got: list[ImuSample] = []
    for k, (a, b) in enumerate(itertools.pairwise(cuts)):
        if k == 1:
            got += [m for m in (imu.step(r) for r in rows[a:b]) if m is not None]
        else:
            ends, samples = imu.block(truth.take(slice(a, b)))
            assert np.array_equal(truth.scalars[a + ends, 0], [m.t for m in samples])
            got += samples
    assert len(got) == len(expected) > 500
    for a, b in zip(expected, got, strict=True):
        _same_message(a, b)
    assert np.array_equal(imu.last_true, whole.last_true)  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["radar", "odometer", "baro"])
def test_a_sample_and_hold_sensor_steps_on_after_a_block(saved_truth: Path, name: str) -> None:
    """sample_block() on the first rows, then step() on the rest: the messages, the true
    error series and the draws that follow are those of stepping every row."""
    sc = _scenario()
    truth = SavedTruthSource(saved_truth, _origin(sc)).truth
    rows = list(truth.rows())
    cut = 1001  # not a multiple of any sensor's decimation
    whole = getattr(SensorSuite(sc, 3), name)
    expected = [m for m in (whole.step(r) for r in rows) if m is not None]
    sensor = getattr(SensorSuite(sc, 3), name)
    got = sensor.sample_block(truth.take(slice(cut)), sensor.sample_rows(cut))
    got += [m for m in (sensor.step(r) for r in rows[cut:]) if m is not None]
    assert len(got) == len(expected) > 50
    for a, b in zip(expected, got, strict=True):
        _same_message(a, b)
    if name != "odometer":  # its scale factor is a constant
        series = "dK_series" if name == "radar" else "bias_series"
        for x, y in zip(getattr(whole, series)(), getattr(sensor, series)(), strict=True):
            assert np.array_equal(x, y)
    assert whole._rng.random() == sensor._rng.random()


@pytest.mark.slow
def test_a_beam_radar_replays_stepped(saved_truth: Path) -> None:
    """Beam geometries track every step: the block path refuses them and a replay steps
    the sensors (every frame, as stepping gives them)."""
    sc = _scenario(**{"sensors.radar.geometry": "janus"})
    assert SensorSuite(sc, 1).radar.tracks_every_step
    assert not SensorSuite(_scenario(), 1).radar.tracks_every_step
    source = SavedTruthSource(saved_truth, _origin(sc))
    with pytest.raises(ValueError, match="tracks every step"):
        next(block_frames(source.truth, SensorSuite(sc, 1), _origin(sc)))
    replayed = list(frames_of(source.sensed(SensorSuite(sc, 4), every_step=False)))
    stepped = list(sensed_frames(source.steps(), SensorSuite(sc, 4), _origin(sc)))
    assert len(replayed) == len(stepped) == len(source.truth)
    _same_frames([f for f in stepped if f.messages], [f for f in replayed if f.messages])


@pytest.mark.slow
def test_a_replay_aligns_the_same_with_and_without_its_recording(
    saved_truth: Path, tmp_path: Path
) -> None:
    """Recorded, a replay steps the sensors (the recording looks at every step); not
    recorded, it takes the block path: the filter's table is the same to the byte."""
    sc = _scenario()
    tables = []
    for record in (True, False):
        out = tmp_path / f"record-{record}"
        run_scenario(sc, seed=11, out_dir=out, record=record, truth_replay=saved_truth)
        tables.append((out / "alignment.csv").read_bytes())
    assert (tmp_path / "record-True" / "recording.rrd").exists()
    assert len(tables[0]) > 10_000 and tables[0] == tables[1]


@pytest.mark.slow
def test_a_replay_in_blocks_gives_the_results_of_one_frame_at_a_time(
    saved_truth: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without sensor logs (their sink needs every frame) the session takes the replay's
    blocks in runs of IMU samples (spied on); with a sink that needs every frame the lane
    takes them one by one instead: the table to the byte and the summary to the bit (its
    wall times aside) are the same."""
    from vehiclesim.output.sinks import SummarySink  # after the pipeline (import cycle)

    sc = _scenario()
    runs: list[int] = []
    run_block = AlignmentSession.step_block

    def spied(self: AlignmentSession, block: FrameBlock):  # type: ignore[no-untyped-def]
        runs.append(len(block))
        return run_block(self, block)

    monkeypatch.setattr(AlignmentSession, "step_block", spied)
    outs = {}
    for frames in (False, True):
        monkeypatch.setattr(SummarySink, "needs_frames", frames)
        outs[frames] = out = tmp_path / f"frames-{frames}"
        run_scenario(
            sc, seed=12, out_dir=out, record=False, truth_replay=saved_truth, sensor_logs=None
        )
        if not frames:
            assert sum(runs) > 1000 and max(runs) == BLOCK_FRAMES
            n_blocks = len(runs)
    assert len(runs) == n_blocks  # the second run went frame by frame
    assert_same_results(*outs.values())


def test_the_run_loop_ends_a_block_at_the_frame_at_the_end() -> None:
    """drive_lanes hands a lane a block up to the first frame at ``end_s`` (to 1e-9 s) and
    stops there; the lane's end time is that frame's."""
    t = np.round(np.arange(1, 11) * 0.1, 12)
    block = FrameBlock(
        t, np.ones(10, bool), np.zeros((10, 3)), np.zeros((10, 3)), [[]] * 10, lambda j: None
    )
    seen: list[np.ndarray] = []

    class Spy(Lane):
        def feed_block(self, block: FrameBlock, imu_rate_hz: float) -> None:
            seen.append(block.t)

        def finish(self, t_end: float) -> float:  # type: ignore[override]
            return t_end

    lane = Spy(KnownStart(None), AlignerConfig(), [])  # type: ignore[arg-type]
    assert drive_lanes([block, block], [lane], 200.0, end_s=0.7 - 5e-10) == [0.7]
    assert len(seen) == 1 and np.array_equal(seen[0], t[:7])


@pytest.mark.slow
@pytest.mark.parametrize("offset_s", [-1e-3, -1.5e-9, -5e-10, 5e-10])
def test_a_replay_ends_on_the_step_the_run_loop_stops_at(
    saved_truth: Path, offset_s: float
) -> None:
    """The run loop stops at the first step at ``end_s`` to 1e-9 s; the block path's
    rows end there too, whichever side of the step's time (sums of steps, never exact)
    ``end_s`` falls on."""
    sc = _scenario()
    source = SavedTruthSource(saved_truth, _origin(sc))
    t_end = float(source.truth.scalars[1000, 0])  # an IMU step (even), mid-drive
    end_s = t_end + offset_s
    stepped = []
    for f in sensed_frames(source.steps(), SensorSuite(sc, 5), _origin(sc)):
        stepped += [f] if f.messages else []
        if f.t >= end_s - 1e-9:  # the rule of vehiclesim.pipeline.loop.drive_lanes
            break
    block = list(frames_of(source.sensed(SensorSuite(sc, 5), every_step=False, end_s=end_s)))
    assert block[-1].t == t_end
    _same_frames(stepped, block)


class _Counter(DecimatingSensor[int]):
    """Samples its 'row' (here: the step's index)."""

    def sample(self, row: int) -> int:  # type: ignore[override]
        return row


@pytest.mark.parametrize("before", [0, 1, 3, 7, 8, 9])
@pytest.mark.parametrize("n", [0, 1, 5, 20])
def test_sample_rows_are_the_steps_that_sample(before: int, n: int) -> None:
    stepped, skipped = _Counter(50, 400), _Counter(50, 400)
    for k in range(before):
        stepped.step(k)  # type: ignore[arg-type]
        skipped.step(k)  # type: ignore[arg-type]
    samples = (stepped.step(before + j) for j in range(n))  # type: ignore[arg-type]
    assert list(skipped.sample_rows(n)) == [m - before for m in samples if m is not None]
    # and both go on in step: the next step samples in both or in neither
    assert (skipped.step(-1) is None) == (stepped.step(-1) is None)  # type: ignore[arg-type]


def test_normal_stream_batches_equal_single_draws() -> None:
    a = NormalStream(np.random.default_rng(4), 6, block=5)
    b = NormalStream(np.random.default_rng(4), 6, block=5)
    singles = np.array([a.next() for _ in range(23)])
    mixed = np.vstack([b.take(3), b.next()[None], b.take(12), b.take(0), b.take(7)])
    assert np.array_equal(singles, mixed)


@pytest.mark.slow
def test_a_recording_takes_a_replay_s_blocks_as_their_frames(
    saved_truth: Path, tmp_path: Path
) -> None:
    """RecordingSink.on_block on a saved truth's blocks (physics rows in their truths:
    poses, slides, jumps) records what on_frame records for each of their frames."""
    import rerun.chunk as rrc

    from vehiclesim.output.recording_sink import RecordingSink

    sc = _scenario()
    source = SavedTruthSource(saved_truth, _origin(sc))
    blocks = list(block_frames(source.truth, SensorSuite(sc, 3), _origin(sc)))
    assert all(isinstance(b, FrameBlock) and b.truth_rows for b in blocks)
    paths = [tmp_path / "blocks.rrd", tmp_path / "frames.rrd"]
    for path, whole in zip(paths, (True, False), strict=True):
        sink = RecordingSink(path, "x", _origin(sc), 200.0, 400.0, None)
        for b in blocks:
            if whole:
                sink.on_block(b)
            else:
                for frame in b.frames():
                    sink.on_frame(frame)
        sink.close(None)
    tables = []
    for path in paths:
        store = rrc.RrdReader(path).stream().collect()
        entities = sorted(line.split()[0] for line in store.summary().splitlines() if line)
        read = {e: store.reader(index="sim_time", contents=e).to_arrow_table() for e in entities}
        wall = ["log_time"]  # the wall clock's column, where an entity has one
        tables.append(
            {e: t.drop_columns([c for c in wall if c in t.column_names]) for e, t in read.items()}
        )
    assert tables[0].keys() == tables[1].keys() and len(tables[0]) > 10
    for e, table in tables[0].items():
        assert table.equals(tables[1][e]), e
