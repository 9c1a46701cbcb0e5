"""The sinks of a run that need no viewer: sensor logs, the alignment table, the summary
and the progress line. (The Rerun recording's sink lives in :mod:`vehiclesim.output.recording`,
the one module that imports rerun.) See :class:`vehiclesim.pipeline.frames.Sink`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from align.aligner_config import AlignerConfig
from align.health import VIBRATION_TAU_S
from align.log_metadata import LogMetadata
from align.log_writer import CsvStreamWriter, LogWriter
from align.messages import ImuSample
from align.units import ARCMIN
from vehiclesim.output.consistency import StateConsistency
from vehiclesim.output.summary import (
    RunSummary,
    build_summary,
    health_summary,
    write_json_atomic,
)
from vehiclesim.output.table import (
    ALIGNMENT_COLUMNS,
    FILE_NAME,
    TABLE_DIGITS,
    TrueSensorValues,
    alignment_row,
)
from vehiclesim.pipeline.frames import Estimate, Frame, FrameBlock, Health, RunResult
from vehiclesim.truth.truth_row import sensor_log_truth_values

ProgressFn = Callable[[float, float, float, np.ndarray | None], None]
"""progress(t s, duration s, wall time s, misalignment error arcmin (3,) or None)."""


class SensorLogSink:
    """The sensor messages and the IMU-point truth in the open log format of
    :mod:`align.logs` (``imu.csv``, ``radar.csv``, ..., ``truth.csv``, ``log.json``;
    ``log_format`` "parquet": ``imu.parquet``, ...)."""

    needs_frames = True

    def __init__(self, out: Path, metadata: LogMetadata, log_format: str = "csv") -> None:
        self._writer = LogWriter(out, metadata, log_format=log_format)

    def on_frame(self, frame: Frame) -> None:
        imu_step = False
        for msg in frame.messages:
            self._writer.write(msg)
            imu_step |= isinstance(msg, ImuSample)
        if imu_step and frame.truth is not None and frame.truth.row is not None:
            self._writer.write_truth(sensor_log_truth_values(frame.truth.row))

    def on_block(self, block: FrameBlock) -> None:
        """:meth:`on_frame` for each frame of the block (so that the session takes the
        block whole)."""
        for frame in block.frames():
            self.on_frame(frame)

    def on_estimate(self, estimate: Estimate) -> None:
        pass

    def close(self, result: RunResult | None) -> None:
        self._writer.close()


class AlignmentTableSink:
    """``alignment.csv``: one row per estimate (:mod:`vehiclesim.output.table`)."""

    needs_frames = False

    def __init__(self, out: Path, true_values: TrueSensorValues | None) -> None:
        self._table = CsvStreamWriter(
            out / FILE_NAME, ALIGNMENT_COLUMNS, significant_digits=TABLE_DIGITS
        )
        self._true = true_values

    def on_frame(self, frame: Frame) -> None:
        pass

    def on_estimate(self, estimate: Estimate) -> None:
        self._table.write_row(
            alignment_row(
                estimate.filter, estimate.error, self._true, estimate.dk_true, estimate.P_phi
            )
        )

    def close(self, result: RunResult | None) -> None:
        self._table.close()


class SummarySink:
    """``summary.json``, written atomically when the run ends well (never for a failed
    run). Keeps the error history for the steady-state and 3-sigma statistics."""

    needs_frames = False

    def __init__(
        self,
        out: Path,
        scenario: str,
        seed: int | None,
        config: AlignerConfig,
        true_values: TrueSensorValues | None,
        extra: Mapping[str, Any],
        states: StateConsistency | None = None,
    ) -> None:
        self.path = out / "summary.json"
        self._scenario, self._seed, self._config = scenario, seed, config
        self._true = true_values
        self._extra = dict(extra)
        self._t: list[float] = []
        self._err: list[np.ndarray] = []
        self._sigma: list[np.ndarray] = []
        self._wall0 = time.perf_counter()
        self._health_t: list[float] = []  # health at every estimate that carries it
        self._ratios: dict[str, list[float]] = {}
        self._vibration: list[tuple[float, float, float]] = []
        self._health: Health | None = None  # the latest
        if states is None and true_values is not None:
            states = StateConsistency.for_filter(true_values, config)
        self._states = states  # may be shared with the recording (scored once)
        self.summary: RunSummary | None = None

    def on_frame(self, frame: Frame) -> None:
        pass

    def on_estimate(self, estimate: Estimate) -> None:
        if self._states is not None:
            self._states.add(estimate)
        if estimate.error is not None:
            self._t.append(estimate.t)
            self._err.append(estimate.error)
            self._sigma.append(estimate.filter.phi_sigma)
        h = estimate.health
        if h is not None:
            n = len(self._health_t)
            self._health_t.append(estimate.t)
            for name, r in h.test_ratio.items():
                ratios = self._ratios.get(name)
                if ratios is None:  # NaN before the measurement's first update; not
                    # setdefault, whose default (n NaNs) would be built at every estimate
                    ratios = self._ratios[name] = [math.nan] * n
                ratios.append(r)
            self._vibration.append(h.vibration)
            self._health = h

    def _health_section(self) -> dict[str, Any]:
        h = self._health
        if h is None:
            return {}
        n = len(self._health_t)
        ratios = {k: np.array(v + [float("nan")] * (n - len(v))) for k, v in self._ratios.items()}
        return {
            "health": health_summary(
                np.array(self._health_t),
                ratios,
                h.updates,
                h.over_half,
                h.over_one,
                np.array(self._vibration),
                VIBRATION_TAU_S,
            )
        }

    def close(self, result: RunResult | None) -> None:
        if result is None:
            return
        est, c, tv = result.final, self._config, self._true
        history = (
            (np.array(self._t), np.array(self._err), np.array(self._sigma)) if self._t else None
        )
        self.summary = build_summary(
            scenario=self._scenario,
            seed=self._seed,
            sim_time_s=result.t_end,
            wall_time_s=time.perf_counter() - self._wall0,
            misalignment_error_rad=result.error,
            misalignment_sigma_rad=est.phi_sigma,
            installation_estimate_rad=est.alpha,
            installation_sigma_rad=est.alpha_sigma,
            installation_truth_rad=None if tv is None else tv.alpha,
            rejected_updates=est.rejected,
            aiding=c.aiding,
            flags={
                "nhc": c.use_nhc,
                "attitude_difference": c.use_attitude_difference,
                "velocity_difference": c.use_velocity_difference,
                "baro": c.use_baro,
            },
            sensor_faults=sum(result.faults.values()),
            radar_scale_factor=(est.dK, est.dK_sigma, result.dk_true),
            gyro_drift_radps=(est.eps, est.eps_sigma, None if tv is None else tv.eps),
            accel_bias_mps2=(est.nabla, est.nabla_sigma, None if tv is None else tv.nabla),
            error_history=history,
            extra={
                "status": "failed" if result.failures else "ok",
                "failures": list(result.failures),
                "covariance_health": {
                    "max_asymmetry": result.covariance_asymmetry,
                    "min_correlation_eigenvalue": result.covariance_min_eigenvalue,
                },
                "sensor_fault_kinds": dict(result.faults),
                "constraint_events": dict(est.constraint_events),
                **self._health_section(),
                **self._states_section(),
                **self._extra,
            },
        )
        if c.aiding != "radar":  # the scale-factor state is the aiding sensor's own
            self.summary[f"{c.aiding}_scale_factor_ppm"] = self.summary.pop(  # type: ignore[literal-required]
                "radar_scale_factor_ppm"
            )
        write_json_atomic(self.path, self.summary)

    def _states_section(self) -> dict[str, Any]:
        if self._states is None:
            return {}
        states = self._states.report()
        warnings = sorted(k for k, v in states.items() if v["warning"])
        return {"states": states, "state_warnings": warnings}


class ProgressSink:
    """Calls ``progress`` (see :data:`ProgressFn`) at every estimate."""

    needs_frames = False

    def __init__(self, progress: ProgressFn, duration_s: float) -> None:
        self._progress = progress
        self._duration_s = duration_s
        self._wall0 = time.perf_counter()

    def on_frame(self, frame: Frame) -> None:
        pass

    def on_estimate(self, estimate: Estimate) -> None:
        err = None if estimate.error is None else estimate.error / ARCMIN
        self._progress(estimate.t, self._duration_s, time.perf_counter() - self._wall0, err)

    def close(self, result: RunResult | None) -> None:
        pass
