"""Aligner.on_imu_run against on_imu sample by sample: the same bits on a drive's log with
every kind of faulty IMU sample and aiding dropouts in it; and a log aligned in blocks
(vehiclesim.pipeline.sources.log_blocks) against the same log frame by frame."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.chunk as rrc
from same_results import assert_same_results

from align.aligner import Aligner
from align.imu_runs import regular_run
from align.logs import nav_from_dict, read_sensor_log
from align.messages import BaroSample, ImuSample, SpeedSample
from align.navigator import Navigator
from vehiclesim.pipeline import align_log, config_from_log, run_scenario
from vehiclesim.pipeline.frames import Frame, FrameBlock, frames_of
from vehiclesim.pipeline.sources import log_blocks, log_frames
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft


@pytest.fixture(scope="module")
def drive_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = with_overrides(load_scenario("smoke"), duration_s=20.0)
    out = tmp_path_factory.mktemp("runs") / "run"
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(c2=0.002))
    run_scenario(
        sc,
        seed=2,
        out_dir=out,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    return out


Message = ImuSample | SpeedSample | BaroSample


def _tampered(messages: list[Message], rng: np.random.Generator) -> list[Message]:
    """The log with faults: non-finite and out-of-range IMU samples, repeated and
    backward time stamps, a gap, an aiding dropout, invalid, spiking, non-finite and
    repeated speed samples, non-finite and backward barometer samples."""
    out: list[Message] = []
    for m in messages:
        if isinstance(m, ImuSample):
            if 4.0 < m.t < 4.06:  # a gap of about 12 samples
                continue
            m = _tampered_imu(m, out[-1].t if out else None, rng.random())
        elif isinstance(m, SpeedSample):
            if 9.0 < m.t < 10.5:  # a dropout
                continue
            if 14.0 < m.t < 14.3:
                m = dataclasses.replace(m, valid=False)
            m = _tampered_speed(m, rng.random())
        elif isinstance(m, BaroSample):
            r = rng.random()
            if r < 0.05:
                m = dataclasses.replace(m, height=math.nan)
            elif r < 0.1:
                m = dataclasses.replace(m, t=m.t - 0.5)  # backwards
        out.append(m)
    return out


def _tampered_imu(m: ImuSample, t_last: float | None, r: float) -> ImuSample:
    if r < 0.01:
        return ImuSample(m.t, np.array([math.nan, 0.0, 0.0]), m.dv_b)
    if r < 0.02:
        return ImuSample(m.t, m.dtheta_b, m.dv_b + np.array([0.0, 0.0, 50.0]))
    if r < 0.025 and t_last is not None:
        return ImuSample(t_last, m.dtheta_b, m.dv_b)  # repeats the last time
    if r < 0.03:
        return ImuSample(m.t - 0.5, m.dtheta_b, m.dv_b)  # backwards
    return m


def _tampered_speed(m: SpeedSample, r: float) -> SpeedSample:
    if r < 0.01:
        return dataclasses.replace(m, speed=m.speed + 20.0)  # a spike
    if r < 0.02:
        return dataclasses.replace(m, t=m.t - 0.05)  # not after the last
    if r < 0.025:
        return dataclasses.replace(m, speed=math.inf)
    return m


def _feed_one_by_one(al: Aligner, messages: list[Message]) -> None:
    on = {ImuSample: al.on_imu, SpeedSample: al.on_speed, BaroSample: al.on_baro}
    for m in messages:
        on[type(m)](m)


def _feed_in_runs(al: Aligner, messages: list[Message], rng: np.random.Generator) -> int:
    """Consecutive IMU samples as runs (cut at random too); the rest one by one."""
    runs, run = 0, []
    for m in [*messages, None]:
        if isinstance(m, ImuSample) and not (run and rng.random() < 0.05):
            run.append(m)
            continue
        if run:
            al.on_imu_run(
                np.array([s.t for s in run]),
                np.array([s.dtheta_b for s in run]),
                np.array([s.dv_b for s in run]),
            )
            runs += 1
            run = []
        if isinstance(m, ImuSample):
            run.append(m)
        elif isinstance(m, SpeedSample):
            al.on_speed(m)
        elif isinstance(m, BaroSample):
            al.on_baro(m)
    return runs


def _feed_in_runs_with_aiding(
    al: Aligner, messages: list[Message], rng: np.random.Generator
) -> int:
    """Consecutive IMU samples as runs, each with the speed and barometer messages
    before it (cut at random too); the messages after the last sample one by one."""
    runs, run, before = 0, [], []
    for m in [*messages, None]:
        if run and (m is None or (isinstance(m, ImuSample) and rng.random() < 0.05)):
            al.on_imu_run(
                np.array([s.t for s, _ in run]),
                np.array([s.dtheta_b for s, _ in run]),
                np.array([s.dv_b for s, _ in run]),
                [b for _, b in run],
            )
            runs += 1
            run = []
        if isinstance(m, ImuSample):
            run.append((m, before))
            before = []
        elif m is not None:
            before.append(m)
    _feed_one_by_one(al, before)
    return runs


def _equal(x: object, y: object) -> bool:
    """Equal to the bit, NaN equal to NaN, dicts value by value."""
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    return bool(np.array_equal(np.asarray(x, float), np.asarray(y, float), equal_nan=True))


def _same(a: Aligner, b: Aligner) -> None:
    for name in ("P", "x"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for field in ("C_b_n", "v_n", "lat", "lon", "h"):
        assert np.array_equal(getattr(a.nav, field), getattr(b.nav, field)), field
        if field != "v_n":
            assert np.array_equal(getattr(a.dr, field), getattr(b.dr, field)), field
    ea, eb = dataclasses.asdict(a.estimate()), dataclasses.asdict(b.estimate())
    for key in ea:
        assert _equal(ea[key], eb[key]), key
    for name in ("events", "faults", "_rate_b"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("rejections", "rejected", "test_ratio_n"):
        assert getattr(a.stats, name) == getattr(b.stats, name), name
    for name in ("_t_imu", "_imu_dt", "_t_update", "_speed_fresh", "_coast", "_n_skipped"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("_speed", "_t_speed", "_speed_invalid", "_baro", "_t_baro", "_dropout"):
        assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize("with_aiding", [False, True])
@pytest.mark.parametrize("faults", [False, True])
def test_imu_runs_give_the_bits_of_one_sample_at_a_time(
    drive_log: Path, faults: bool, with_aiding: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs of IMU samples alone, or with the speed and barometer messages between them
    (faulty ones too: a speed spike, a speed or barometer time stamp not after the last,
    non-finite values), against each message fed on its own; and the runs really taken
    in compiled passes, few samples left to on_imu."""
    messages, meta, _ = read_sensor_log(drive_log)
    config = config_from_log(meta, {})
    nav0 = nav_from_dict(meta["initial_nav"])
    messages = [
        m
        for m in messages
        if m.t > nav0.t and (not isinstance(m, SpeedSample) or m.source == config.aiding)
    ]
    if faults:
        messages = _tampered(messages, np.random.default_rng(7))
    one, runs = Aligner(config, nav0), Aligner(config, nav0)
    _feed_one_by_one(one, messages)
    if with_aiding:  # one message list a sample, or a clear error
        with pytest.raises(ValueError, match="2 message lists for 3 IMU samples"):
            Aligner(config, nav0).on_imu_run(
                np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), [[], []]
            )
    feed = _feed_in_runs_with_aiding if with_aiding else _feed_in_runs
    # a fast path that gives up early still gives the same bits (the samples the slow
    # way, or one compiled run each), so the samples left to on_imu and the compiled
    # runs are counted
    one_by_one, compiled_runs = [], []
    slow, nav_run = runs.on_imu, Navigator.run
    runs.on_imu = lambda s: (one_by_one.append(s.t), slow(s))[-1]  # type: ignore[method-assign]

    def counted_run(nav: Navigator, *a: Any) -> None:
        if nav is runs.navigator:
            compiled_runs.append(a[4] - a[3])
        nav_run(nav, *a)

    monkeypatch.setattr(Navigator, "run", counted_run)
    n_runs = feed(runs, messages, np.random.default_rng(8))
    assert n_runs > (100 if with_aiding else 1000)
    _same(one, runs)
    n_imu = sum(isinstance(m, ImuSample) for m in messages)
    assert len(one_by_one) < (0.08 if faults else 0.001) * n_imu, len(one_by_one)
    # messages inside the runs: about 11 samples a run here (the filter's steps and the
    # random cuts end them), between them 3.6 (a speed every 4 samples)
    assert n_imu / len(compiled_runs) > (6.0 if with_aiding else 2.5)
    assert len(one.stats.rejected) and one._t_update > 19.0  # the filter ran to the end
    if faults:
        kinds = set(one.faults)
        assert {"imu_nonfinite", "imu_range", "imu_time", "imu_gap", "speed_dropout"} <= kinds
        assert {"speed_spike", "speed_time", "speed_nonfinite", "speed_invalid"} <= kinds
        assert {"baro_nonfinite", "baro_time"} <= kinds
        assert any("aiding speed back" in text for _, text in one.events)


def test_a_regular_run_stops_where_on_imu_would_report() -> None:
    """regular_run on clean samples takes them all and follows the jitter; each kind of
    irregular sample stops it there; the filter's step ends it after its sample."""
    n, dt = 10, 0.005
    t = 1.0 + dt * np.arange(1, n + 1)
    dth, dv = np.full((n, 3), 1e-4), np.full((n, 3), 1e-3)

    def run(t=t, dth=dth, dv=dv, t_speed=1.02, known=True, invalid=False, **kw):  # type: ignore[no-untyped-def]
        speeds = np.tile([t_speed, 5.0, float(known), float(invalid)], (n, 1))
        args = dict(
            k0=0,
            k1=n,
            t_imu=1.0,
            imu_dt=dt,
            gyro_range=8.0,
            accel_range=160.0,
            speeds=speeds,
            speed_timeout=0.05,
            fresh=True,
            t_update=0.96,
            update_interval=0.1 - 1e-9,
        )
        args.update(kw)
        if args["k0"]:
            args["speeds"] = args["speeds"][args["k0"] :]
        return regular_run(t, dth, dv, *args.values())

    k, due, imu_dt = run()
    assert (k, due) == (n, False) and imu_dt == pytest.approx(dt)
    assert run(k1=7)[:2] == (7, False)  # no further than the messages taken
    assert run(t_update=0.92)[:2] == (4, True)  # 1.02 - 0.92 >= 0.1 - 1e-9
    assert run(k0=3, t_imu=float(t[2]))[0] == n
    for i, (tt, a, v) in enumerate(
        [
            (t, np.where(np.arange(n)[:, None] == 6, np.nan, dth), dv),  # not finite
            (t, dth, np.where(np.arange(n)[:, None] == 6, 10.0, dv)),  # beyond the range
            (np.where(np.arange(n) == 6, t[5], t), dth, dv),  # not advancing
            (np.where(np.arange(n) >= 6, t + 0.01, t), dth, dv),  # a gap
        ]
    ):
        assert run(t=tt, dth=a, dv=v)[0] == 6, i
    assert run(t_speed=0.974)[0] == 4  # the speed turns stale at the 5th (1.025 s)
    renewed = np.tile([0.974, 5.0, 1.0, 0.0], (n, 1))
    renewed[3:, 0] = 1.02  # a new speed before the 4th sample: fresh on to the end
    assert run(speeds=renewed)[0] == n
    held = np.array([[0.974, 5.0, 1.0, 0.0]])  # one row: it holds for every sample
    assert run(speeds=held)[0] == 4 and run(speeds=held[:, :] + [0.05, 0, 0, 0])[0] == n
    assert run(invalid=True)[0] == 0  # flagged invalid since the last sample
    assert run(known=False)[0] == n  # no speed: nothing to turn stale


def _same_frame(a: Frame, b: Frame) -> None:
    assert a.t == b.t and len(a.messages) == len(b.messages)
    for x, y in zip(a.messages, b.messages, strict=True):
        assert type(x) is type(y)
        for field in dataclasses.fields(x):
            u, v = getattr(x, field.name), getattr(y, field.name)
            assert u == v if isinstance(u, str) else _equal(u, v), field.name
    ta, tb = a.truth, b.truth
    assert (ta is None) == (tb is None)
    if ta is not None:
        assert np.array_equal(ta.C_b_n, tb.C_b_n) and np.array_equal(ta.imu_w, tb.imu_w)


def test_a_log_in_blocks_gives_the_frames_of_the_log(drive_log: Path) -> None:
    """log_blocks' parts give log_frames' frames, messages and truth to the bit; a log with
    two IMU samples at one time stamp goes frame by frame."""
    messages, meta, truth = read_sensor_log(drive_log)
    nav0 = nav_from_dict(meta["initial_nav"])
    origin = (nav0.lat, nav0.lon, nav0.h)
    items = list(log_blocks(messages, truth, origin))
    assert all(isinstance(b, FrameBlock) for b in items) and len(items) > 10
    frames = list(log_frames(messages, truth, origin))
    blocked = list(frames_of(items))
    assert len(blocked) == len(frames) > 4000
    for a, b in zip(frames, blocked, strict=True):
        _same_frame(a, b)
    assert sum(f.truth is not None for f in frames) > 3000
    i = next(k for k, m in enumerate(messages) if isinstance(m, ImuSample) and k > 100)
    twice = [*messages[: i + 1], messages[i], *messages[i + 1 :]]
    items = list(log_blocks(twice, truth, origin))
    assert not any(isinstance(b, FrameBlock) for b in items)
    for a, b in zip(log_frames(twice, truth, origin), items, strict=True):
        _same_frame(a, b)


def _scalar_series(rrd: Path) -> dict[str, list]:
    """Every column of every entity of a recording, by name, nulls dropped (but the wall
    clock's, ``log_time``)."""
    store = rrc.RrdReader(rrd).stream().collect()
    out: dict[str, list] = {}
    for line in store.summary().splitlines():
        if not line.strip():
            continue
        entity = line.split()[0]
        table = store.reader(index="sim_time", contents=entity).to_arrow_table()
        for name in table.column_names:
            if name != "log_time":
                out[f"{entity} {name}"] = table[name].drop_null().to_pylist()
    return out


def test_a_log_aligns_the_same_in_blocks_as_frame_by_frame(
    drive_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """align_log takes the log in blocks, the recording included (its on_block); frame by
    frame (log_frames in their place) the table is the same to the byte, the summary to
    the bit but for its wall times, and the recording holds the same series."""
    from vehiclesim.pipeline import run as run_module

    outs = {"blocks": tmp_path / "blocks", "frames": tmp_path / "frames"}
    align_log(drive_log, outs["blocks"], record=True)
    monkeypatch.setattr(run_module, "log_blocks", log_frames)
    align_log(drive_log, outs["frames"], record=True)
    assert_same_results(*outs.values())
    series = [_scalar_series(o / "recording.rrd") for o in outs.values()]
    assert series[0] == series[1]
    assert sum(len(v) for k, v in series[0].items() if "imu" in k) > 1000
