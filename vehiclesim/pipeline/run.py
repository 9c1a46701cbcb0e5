"""Live runs and log replays, both through the one run loop (:mod:`.loop`).

A live run drives a truth source (PyBullet by default, an analytic motion, or the saved
physics truth of an earlier run) through the virtual sensors, into one filter
(:func:`run_scenario`) or several on the same drive (:func:`run_filters`); a log replay
reads a recorded sensor log (:func:`align_log`). The loop gives every frame to every
sink, the session's estimates to every sink, and the result (or ``None`` if the run
failed) to every sink's ``close``. One run is a pure function of the scenario and its seed: the
master seed is split with ``numpy.random.SeedSequence`` into physics, sensor and
coarse-alignment streams.
"""

from __future__ import annotations

import importlib
import itertools
import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from align.aligner_config import AlignerConfig
from align.coarse import given_coarse_alignment
from align.log_metadata import SPEED_MODEL_SETTINGS
from align.log_writer import make_metadata
from align.logs import (
    LOG_FORMATS,
    LogFormatError,
    LogMetadata,
    nav_from_dict,
    nav_to_dict,
    read_sensor_log,
)
from align.messages import SpeedSample
from align.strapdown import NavState
from align.units import DEG
from vehiclesim.output.consistency import StateConsistency
from vehiclesim.output.folder import prepare_run_folder
from vehiclesim.output.sinks import (
    AlignmentTableSink,
    ProgressFn,
    ProgressSink,
    SensorLogSink,
    SummarySink,
)
from vehiclesim.output.summary import RunSummary
from vehiclesim.output.table import TrueSensorValues
from vehiclesim.pipeline.filter_config import aligner_config
from vehiclesim.pipeline.frames import Frame, FrameBlock, RunResult, Sink
from vehiclesim.pipeline.log_config import config_from_log
from vehiclesim.pipeline.loop import Lane, drive, drive_lanes
from vehiclesim.pipeline.physics_process import PhysicsProcessSource, usable_cpus
from vehiclesim.pipeline.sensing import sensed_frames, steps_each, streamed_frames
from vehiclesim.pipeline.session import KnownStart, Start, StaticStart
from vehiclesim.pipeline.sources import (
    BlockTruthSource,
    ChassisSource,
    PhysicsSource,
    SavedTruthSource,
    TruthSource,
    TruthStep,
    log_blocks,
)
from vehiclesim.scenario import Scenario, with_overrides
from vehiclesim.sensors.suite import SensorSuite
from vehiclesim.truth.truth_log import TruthLog
from vehiclesim.truth.types import ChassisState


class RunFailed(RuntimeError):
    """A run that ended without an honest result; ``summary.json`` says ``"status":
    "failed"`` and lists the failures, which this message repeats."""


def _raise_if_failed(result: RunResult) -> None:
    if result.failures:
        raise RunFailed("; ".join(result.failures))


def true_sensor_values(suite: SensorSuite) -> TrueSensorValues:
    e = suite.true_errors
    return TrueSensorValues(
        np.asarray(e.installation_rad, dtype=float),
        np.asarray(e.imu.gyro_bias_b, dtype=float),
        np.asarray(e.imu.accel_bias_b, dtype=float),
    )


def _given_start(
    scenario: Scenario, first: TruthStep, ss_align: np.random.SeedSequence
) -> NavState:
    """The paper's protocol on the first truth row: the IMU truth rotated by the configured
    coarse error, the horizontal position off by the configured distance in a seeded
    random direction."""
    a, row = scenario.alignment, first.row
    truth = NavState(row.t, row.C_b_n, row.imu_v_n, row.imu_lat, row.imu_lon, row.imu_h)
    bearing = np.random.default_rng(ss_align).uniform(0.0, 2.0 * math.pi)
    return given_coarse_alignment(
        truth,
        np.asarray(a.initial_attitude_error_deg, dtype=float) * DEG,
        a.initial_position_error_m,
        bearing,
    )


def _truth_source(
    scenario: Scenario,
    ss_physics: np.random.SeedSequence,
    origin: Any,
    chassis_source: Iterable[ChassisState] | None,
    truth_replay: str | Path | None,
    truth_log: TruthLog | None,
    physics_process: bool = False,
) -> TruthSource:
    if truth_replay is not None:
        return SavedTruthSource(truth_replay, origin)
    if chassis_source is not None:
        return ChassisSource(scenario, chassis_source, truth_log)
    seed = int(ss_physics.generate_state(1)[0])
    if physics_process:
        return PhysicsProcessSource(scenario, seed, truth_log)
    return PhysicsSource(scenario, seed, truth_log)


def _log_metadata(
    scenario: Scenario,
    seed: int,
    suite: SensorSuite,
    config: AlignerConfig,
    nav0: NavState | None,
    rigid: bool,
) -> LogMetadata:
    s, o = scenario.sensors, scenario.origin
    models = {}
    for source in ("radar", "odometer"):
        sc = with_overrides(scenario, **{"alignment.aiding": source})
        model = asdict(aligner_config(sc, rigid_chassis=rigid))
        models[source] = {k: model[k] for k in SPEED_MODEL_SETTINGS}
    return make_metadata(
        scenario.name,
        s.imu.rate_hz,
        s.imu.lever_arm_m,
        s.radar.rate_hz,
        s.radar.lever_arm_m,
        s.odometer.rate_hz,
        s.baro.rate_hz,
        o.lat_deg,
        o.lon_deg,
        o.h_m,
        seed=seed,
        ideal_sensors=suite.ideal,
        aligner_config=asdict(config),
        speed_sensor_models=models,
        coarse_s=scenario.alignment.coarse_duration_s,
        **({} if nav0 is None else {"initial_nav": nav_to_dict(nav0)}),
    )


RIGID_CHASSIS = "rigid"  # truth_physics.npz "chassis": an analytic body on its path


def is_rigid_chassis(
    chassis_source: Iterable[ChassisState] | None, truth_replay: str | Path | None
) -> bool:
    """Whether the truth is a rigid body moved along its path (a chassis source, or the
    replay of one), which the constraint's known deviation (tyre slip, squat) does not
    fit."""
    if chassis_source is not None:
        return True
    if truth_replay is None:
        return False
    with np.load(truth_replay) as z:
        return "chassis" in z.files and str(z["chassis"]) == RIGID_CHASSIS


def run_scenario(
    scenario: Scenario,
    seed: int | None = None,
    out_dir: str | Path = "out/run",
    *,
    record: bool = True,
    progress: ProgressFn | None = None,
    chassis_source: Iterable[ChassisState] | None = None,
    truth_replay: str | Path | None = None,
    save_physics_truth: bool = True,
    sensor_logs: str | None = "csv",
    physics_process: bool | None = None,
) -> RunSummary:
    """Run one scenario and return its summary (also written to ``summary.json``).

    The truth comes from PyBullet (default), from ``chassis_source`` (chassis states
    starting at t = 0 at the physics rate, e.g. :mod:`vehiclesim.truth.analytic`), or from
    ``truth_replay``: the ``truth_physics.npz`` of an earlier run of the same scenario,
    replayed through fresh sensors (this seed) and the aligner without PyBullet.

    Outputs besides ``summary.json`` and ``alignment.csv``: ``record`` the Rerun
    recording; ``save_physics_truth`` ``truth_physics.npz`` (every physics step, what a
    truth replay needs; never written by a replay); ``sensor_logs`` the sensor log in
    that format of :data:`align.logs.LOG_FORMATS` ("csv" or "parquet"), None for none.
    ``physics_process``: step PyBullet in a second process
    (:mod:`vehiclesim.pipeline.physics_process`, the same numbers); None: when this
    process has a second CPU (and is on POSIX, which passes the child its pipe).
    """
    (out,) = run_filters(
        scenario,
        [({}, out_dir)],
        seed,
        record=record,
        progress=progress,
        chassis_source=chassis_source,
        truth_replay=truth_replay,
        save_physics_truth=save_physics_truth,
        sensor_logs=sensor_logs,
        physics_process=physics_process,
    )
    if isinstance(out, Exception):
        raise out
    return out


FilterVariant = tuple[Mapping[str, object], str | Path]
"""A filter on a drive: its ``alignment.*`` overrides of the scenario, its run folder."""


def run_filters(
    scenario: Scenario,
    filters: Sequence[FilterVariant],
    seed: int | None = None,
    *,
    record: bool = True,
    progress: ProgressFn | None = None,
    chassis_source: Iterable[ChassisState] | None = None,
    truth_replay: str | Path | None = None,
    save_physics_truth: bool = True,
    sensor_logs: str | None = "csv",
    physics_process: bool | None = None,
) -> list[RunSummary | Exception]:
    """One drive of ``scenario`` (see :func:`run_scenario`) through several filters: each
    of ``filters`` with its own ``alignment.*`` overrides (the gating, the constraint, the
    aiding sensor: nothing that changes the car or its sensors) and its own run folder,
    fed the same samples in one loop (:func:`~vehiclesim.pipeline.loop.drive_lanes`).
    Returns per filter, in order, its summary or what made it fail (a failed filter does
    not stop the others). The sensor log, the physics truth and the progress belong to
    the first filter's folder; each folder's results equal a run of that filter alone."""
    _check_filters(filters, sensor_logs)
    seed = scenario.seed if seed is None else int(seed)
    inputs = () if truth_replay is None else (truth_replay,)
    outs = [prepare_run_folder(out_dir, inputs) for _, out_dir in filters]
    ss_physics, ss_sensors, ss_align = np.random.SeedSequence(seed).spawn(3)
    o = scenario.origin
    origin = (math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m)
    truth_log = TruthLog() if save_physics_truth and truth_replay is None else None
    if physics_process is None:  # the child's pipe is passed as a POSIX file descriptor
        physics_process = os.name == "posix" and usable_cpus() >= 2
    source = _truth_source(
        scenario, ss_physics, origin, chassis_source, truth_replay, truth_log, physics_process
    )
    try:
        # what needs no truth is made before the first step arrives: a physics process
        # takes a second or two to start, which the parent would otherwise spend waiting
        suite = SensorSuite(scenario, ss_sensors)
        true_values = true_sensor_values(suite)
        rigid = is_rigid_chassis(chassis_source, truth_replay)
        extra = {
            "ideal_sensors": suite.ideal,
            "source": "live" if truth_replay is None else f"truth replay {truth_replay}",
        }
        if record:
            importlib.import_module("vehiclesim.output.recording_sink")  # rerun: ~0.5 s
        # only a recording looks at every step
        first, frames = _first_and_frames(source, suite, origin, record, scenario.duration_s)
        if first is None:
            raise RuntimeError("the chassis source produced no state")
        lanes, summaries = [], []
        for i, ((overrides, _), out) in enumerate(zip(filters, outs, strict=True)):
            sc = with_overrides(scenario, **overrides) if overrides else scenario
            config = aligner_config(sc, rigid_chassis=rigid)
            if sc.alignment.coarse == "static":
                nav0, start = None, StaticStart(sc.alignment.coarse_duration_s, *origin)
            else:
                nav0 = _given_start(sc, first, ss_align)
                start = KnownStart(nav0)
            states = StateConsistency.for_filter(true_values, config)  # summary's, recording's
            summaries.append(SummarySink(out, sc.name, seed, config, true_values, extra, states))
            sinks: list[Sink] = [AlignmentTableSink(out, true_values)]
            if sensor_logs is not None and i == 0:
                metadata = _log_metadata(sc, seed, suite, config, nav0, rigid)
                sinks.insert(0, SensorLogSink(out, metadata, sensor_logs))
            if record:
                sinks.append(_recording_sink(out, sc, origin, states, true_values, source))
            if progress is not None and i == 0:
                sinks.append(ProgressSink(progress, sc.duration_s))
            # the summary last: summary.json is written after every other file
            lanes.append(Lane(start, config, [*sinks, summaries[-1]]))
        results = drive_lanes(frames, lanes, scenario.sensors.imu.rate_hz, scenario.duration_s)
    finally:
        source.close()
    if truth_log is not None:
        chassis = np.array(RIGID_CHASSIS if rigid else "pybullet")
        np.savez_compressed(outs[0] / "truth_physics.npz", **truth_log.as_dict(), chassis=chassis)
    return [_outcome(r, summary) for r, summary in zip(results, summaries, strict=True)]


def _first_and_frames(
    source: TruthSource, suite: SensorSuite, origin: Any, every_step: bool, end_s: float
) -> tuple[TruthStep | None, Iterator[Frame | FrameBlock]]:
    """The source's first step (a known start takes its truth; None: it has none) and the
    frames of the drive up to ``end_s``: the sensors a block at a time unless
    :func:`steps_each` says otherwise, bit for bit what stepping gives (a saved truth's
    blocks, :func:`block_frames`; a live source's, :func:`streamed_frames`), every
    physics step with them where a sink looks at ``every_step`` (a recording)."""
    if isinstance(source, SavedTruthSource):
        return next(source.steps(), None), source.sensed(suite, every_step, end_s)
    if isinstance(source, BlockTruthSource) and not steps_each(suite, every_step):
        blocks = source.blocks(end_s)
        first_block = next(blocks, None)
        if first_block is None:
            return None, iter(())
        all_blocks = itertools.chain([first_block], blocks)
        frames = streamed_frames(all_blocks, suite, origin, end_s, every_step)
        return first_block.step(0), frames
    steps = source.steps()
    first = next(steps, None)
    if first is None:
        return None, iter(())
    return first, sensed_frames(itertools.chain([first], steps), suite, origin)


def _check_filters(filters: Sequence[FilterVariant], sensor_logs: str | None) -> None:
    if sensor_logs is not None and sensor_logs not in LOG_FORMATS:
        raise ValueError(f"sensor_logs {sensor_logs!r}: expected one of {LOG_FORMATS} or None")
    if not filters:
        raise ValueError("run_filters: no filter to run")
    for overrides, _ in filters:
        for key in overrides:
            if not key.startswith("alignment."):
                raise ValueError(
                    f"filter override {key!r}: one drive serves filters that differ only "
                    "in alignment.* settings"
                )


def _outcome(result: RunResult | Exception, summary: SummarySink) -> RunSummary | Exception:
    """A filter's summary, or why it has none (its exception, or its failures)."""
    if isinstance(result, Exception):
        return result
    if result.failures:
        return RunFailed("; ".join(result.failures))
    assert summary.summary is not None
    return summary.summary


def _recording_sink(
    out: Path,
    scenario: Scenario,
    origin: Any,
    states: StateConsistency,
    true_values: TrueSensorValues,
    source: TruthSource,
) -> Sink:
    from vehiclesim.output.recording_sink import RecordingSink  # rerun: only when recording

    return RecordingSink(
        out / "recording.rrd",
        scenario.name,
        origin,
        scenario.sensors.imu.rate_hz,
        scenario.physics.rate_hz,
        true_values,
        source.scenery,
        scenario.route_length_m,
        states=states,
    )


def align_log(
    logdir: str | Path,
    out_dir: str | Path,
    *,
    overrides: dict[str, object] | None = None,
    record: bool = True,
    progress: ProgressFn | None = None,
) -> RunSummary:
    """Run the aligner on a recorded sensor log (the :mod:`align.logs` format).

    The filter model comes from the log's ``aligner_config`` (written by a live run) or,
    for a user's own log, from the defaults (the paper's sensor grades) with the lever
    arms of ``log.json``; ``overrides`` (``{"alignment.use_nhc": False, ...}``, as from the
    command line) switch measurement sets and the aiding. The initial attitude is the
    log's ``initial_nav`` or, without it, a static coarse alignment over the first
    ``coarse_s`` seconds (the car must stand still then). ``truth.csv``, when present,
    scores the result; without it the errors are null.
    """
    messages, meta, truth = read_sensor_log(logdir)
    config = config_from_log(meta, overrides or {})
    out = prepare_run_folder(out_dir, (logdir,))  # a failed run leaves no older results
    if not any(isinstance(m, SpeedSample) and m.source == config.aiding for m in messages):
        raise RunFailed(
            f"{logdir}: no {config.aiding} speed samples ({config.aiding}.csv "
            "missing or empty): the aiding stream never arrived"
        )
    origin_d = meta.get("origin") or {}
    if "initial_nav" in meta:
        nav0 = nav_from_dict(meta["initial_nav"])
        start: Start = KnownStart(nav0)
        origin = (nav0.lat, nav0.lon, nav0.h)
    elif not origin_d:
        raise LogFormatError(
            f"{logdir}/log.json: needs 'initial_nav' or 'origin' (lat_deg, "
            "lon_deg, h_m) to start the navigation"
        )
    else:
        start = StaticStart(
            float(meta.get("coarse_s", 30.0)),
            math.radians(origin_d["lat_deg"]),
            math.radians(origin_d["lon_deg"]),
            float(origin_d["h_m"]),
        )
    if origin_d:
        origin = (
            math.radians(origin_d["lat_deg"]),
            math.radians(origin_d["lon_deg"]),
            float(origin_d["h_m"]),
        )
    issues = [str(x) for x in meta.get("issues", [])]
    name = str(meta.get("scenario", "log"))
    imu_rate = float(meta["sensors"]["imu"]["rate_hz"])  # from the time stamps if not given
    summary = SummarySink(
        out,
        name,
        meta.get("seed"),
        config,
        None,
        {"source": f"log {Path(logdir)}", "log_issues": issues[:100]},
    )
    sinks: list[Sink] = [AlignmentTableSink(out, None)]
    if record:
        from vehiclesim.output.recording_sink import RecordingSink

        sinks.append(
            RecordingSink(
                out / "recording.rrd",
                f"{name} (replay)",
                origin,
                imu_rate,
                None,
                None,
                notes=tuple(f"log: {i}" for i in issues),
            )
        )
    if progress is not None:
        sinks.append(ProgressSink(progress, messages[-1].t if messages else 0.0))
    sinks.append(summary)
    frames = log_blocks(messages, truth, origin)
    _raise_if_failed(drive(frames, start, config, imu_rate, sinks))
    assert summary.summary is not None
    return summary.summary
