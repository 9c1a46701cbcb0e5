"""Campaign trials as pure functions: (scenario, variant, seed) in, one table row out.

A variant is a named set of scenario overrides (:data:`VARIANTS`). The trials of one
seed are run together by :func:`seed_trials`: variants that differ only in the filter
(``alignment.*`` settings: the gating, the constraint, the aiding sensor; equal
:func:`drive_settings`) share one live drive of the car (PyBullet, sensors drawn from
the seed), each filter fed the same samples in the same loop
(:func:`~vehiclesim.pipeline.run.run_filters`), so radar and odometer aiding meet the
very same slips; a variant that changes the car or its sensors drives again with the
same seed. Nothing depends on state outside the arguments, so a seed's trials run the
same in a local process or on a Dask worker, and its rows are identical.

A row (:data:`ROW_FIELDS`): scenario, variant, seed; the final misalignment error and
sigma (E, N, U, arcmin), the attitude NEES at the end; per estimated state the final
error and sigma in its unit, its status, the fraction of the run it spent inside 3 sigma
and whether it warned; times to converge within 1' (tilt: E and N) and 5' (up);
rejected updates by measurement; slides the filter saw and constraint lock-outs it
recovered; wall time (of the drive, which the variants on it share); project version
and commit. Beside the row,
a trial's history (error and sigma of E, N, U against time, 1 Hz) draws the convergence
envelope over seeds.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from align import __version__
from vehiclesim.output.table import FILE_NAME as TABLE_FILE
from vehiclesim.output.table import read_alignment_table
from vehiclesim.scenario import Scenario, parse_scenario, with_overrides

VARIANTS: dict[str, dict[str, object]] = {
    "full": {},
    "no-nhc": {"alignment.use_nhc": False},
    "no-attitude-diff": {"alignment.use_attitude_difference": False},
    "no-gating": {"alignment.gating": False},
    "odometer": {"alignment.aiding": "odometer"},
    "odometer-no-gating": {"alignment.aiding": "odometer", "alignment.gating": False},
    "linear-tyre": {"alignment.road_friction": 0.0},
    "white-constraint": {"alignment.constraint_correlation_updates": 0},
    # who drives and how the radar looks at the road: these change the drive
    "calm-driver": {"driver.model": "human", "driver.preset": "calm"},
    "nervous-driver": {"driver.model": "human", "driver.preset": "nervous"},
    "single-beam": {"sensors.radar.geometry": "single"},
    "janus": {"sensors.radar.geometry": "janus"},
}
"""Named settings a campaign compares (overrides of the scenario): the filter's
(``alignment.*``, sharing one drive), the driver's and the radar's (a drive each).
Joined with ``+`` they combine: ``nervous-driver+odometer`` (:func:`variant_overrides`)."""


def variant_overrides(variant: str) -> dict[str, object]:
    """The scenario overrides of a variant name: one of :data:`VARIANTS` or several
    joined with ``+``, whose settings must not contradict each other."""
    merged: dict[str, object] = {}
    for part in variant.split("+"):
        if part not in VARIANTS:
            raise ValueError(
                f"unknown variant {part!r} in {variant!r}: choose from {sorted(VARIANTS)}"
            )
        for key, value in VARIANTS[part].items():
            if merged.get(key, value) != value:
                raise ValueError(
                    f"variant {variant!r} sets {key} twice, to {merged[key]!r} and {value!r}"
                )
            merged[key] = value
    return merged


CONVERGED_TILT_ARCMIN = 1.0
CONVERGED_UP_ARCMIN = 5.0
HISTORY_RATE_HZ = 1.0
_AXES = ("east", "north", "up")
_MEASUREMENTS = ("attitude", "velocity", "nhc", "baro")


def filter_only(overrides: Mapping[str, object]) -> bool:
    """True when a variant changes only the filter (it can share another's drive)."""
    return not drive_settings(overrides)


def drive_settings(overrides: Mapping[str, object]) -> dict[str, object]:
    """The part of a variant's overrides that changes the car or its sensors: variants
    with equal drive settings share one drive."""
    return {k: v for k, v in overrides.items() if not k.startswith("alignment.")}


@dataclass(frozen=True)
class TrialResult:
    """One trial: its table row and its history at :data:`HISTORY_RATE_HZ`: t (N,) s,
    err (N, 3) and sigma (N, 3) arcmin E N U, P (N, 3, 3) arcmin^2 the attitude block."""

    row: dict[str, Any]
    t: np.ndarray
    err: np.ndarray
    sigma: np.ndarray
    P: np.ndarray


def time_within(t: np.ndarray, err: np.ndarray, limit: float) -> float:
    """First time after which every |err| (N,) or (N, k) stays below ``limit`` (nan if
    never)."""
    bad = np.abs(err) >= limit
    outside = np.nonzero(bad if bad.ndim == 1 else bad.any(axis=1))[0]
    if len(outside) == 0:
        return float(t[0])
    i = outside[-1] + 1
    return float(t[i]) if i < len(t) else math.nan


@cache
def project_commit() -> str:
    """The git commit of the project's checkout ("unknown" outside one)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def attitude_covariance(col: Mapping[str, np.ndarray]) -> np.ndarray:
    """The attitude covariance (N, 3, 3), arcmin^2 E N U, from an alignment table's
    ``p_*`` columns."""
    pe, pn, pu, pen, peu, pnu = (col[c] for c in ("p_ee", "p_nn", "p_uu", "p_en", "p_eu", "p_nu"))
    return np.stack(
        [np.stack([pe, pen, peu], 1), np.stack([pen, pn, pnu], 1), np.stack([peu, pnu, pu], 1)], 1
    )


def trial_result(folder: Path, scenario: str, variant: str, seed: int) -> TrialResult:
    """The row and history of a finished trial folder (``summary.json``, alignment table)."""
    summary = json.loads((folder / "summary.json").read_text())
    col = read_alignment_table(folder / TABLE_FILE)
    t = col["t"]
    err = np.stack([col[f"err_{a}"] for a in "enu"], axis=1)
    sigma = np.stack([col[f"sigma_{a}"] for a in "enu"], axis=1)
    P_t = attitude_covariance(col)
    P = P_t[-1]
    row: dict[str, Any] = {"scenario": scenario, "variant": variant, "seed": int(seed)}
    row["failure"] = ""
    for i, axis in enumerate(_AXES):
        row[f"error_{axis}_arcmin"] = float(err[-1, i])
        row[f"sigma_{axis}_arcmin"] = float(sigma[-1, i])
    row["nees"] = float(err[-1] @ np.linalg.solve(P, err[-1]))
    for name, st in sorted((summary.get("states") or {}).items()):
        row[f"{name}_error"] = _number(st.get("error"))
        row[f"{name}_sigma"] = _number(st.get("sigma"))
        row[f"{name}_status"] = st.get("status", "")
        row[f"{name}_inside_3sigma"] = _number(st.get("inside_3sigma_fraction"))
        row[f"{name}_warning"] = bool(st.get("warning", False))
    row["t_converge_tilt_s"] = time_within(t, err[:, :2], CONVERGED_TILT_ARCMIN)
    row["t_converge_up_s"] = time_within(t, err[:, 2], CONVERGED_UP_ARCMIN)
    rejected = summary.get("rejected_updates", {})
    for m in _MEASUREMENTS:
        row[f"rejected_{m}"] = int(rejected.get(m, 0))
    events = summary.get("constraint_events", {})
    row["slides"] = int(events.get("slides", 0))
    row["constraint_lockouts"] = int(events.get("lockouts", 0))
    row["wall_time_s"] = float(summary["wall_time_s"])
    row["version"] = __version__
    row["commit"] = project_commit()
    keep = _decimate(t, HISTORY_RATE_HZ)
    return TrialResult(row, t[keep], err[keep], sigma[keep], P_t[keep])


def failed_result(
    scenario: str, variant: str, seed: int, wall_s: float, err: BaseException
) -> TrialResult:
    """The row of a trial that raised: its key, ``failure`` naming the error, NaN
    numbers (statistics leave it out and count it)."""
    row: dict[str, Any] = {"scenario": scenario, "variant": variant, "seed": int(seed)}
    row["failure"] = f"{type(err).__name__}: {err}"[:500]
    row["wall_time_s"] = float(wall_s)
    row["version"] = __version__
    row["commit"] = project_commit()
    empty = np.zeros((0, 3))
    return TrialResult(row, np.zeros(0), empty, empty, np.zeros((0, 3, 3)))


def seed_trials(
    scenario_json: str,
    variants: Sequence[str],
    seed: int,
    keep_dir: str | None = None,
    drives: Mapping[str, str] | None = None,
) -> list[TrialResult]:
    """Run every variant of one seed (see the module docstring); returns one result per
    variant, in order. ``keep_dir``: keep the trial folders (alignment table, summary;
    the drive's sensor log and physics truth in its first variant's folder) under
    ``keep_dir/<variant>/seed_NNN``, where a finished trial (its summary written) is read
    back, not run again; None: a temporary folder, removed. ``drives``: per
    :func:`drive_key`, the ``truth_physics.npz`` of this scenario and seed driven before
    with those drive settings (a kept campaign drive): replayed instead of driven, which
    with the same seed gives the very same sensor samples, so a changed filter is
    measured again without PyBullet; a drive setting it lacks is driven."""
    scenario = parse_scenario(json.loads(scenario_json))
    work = Path(keep_dir) if keep_dir else Path(tempfile.mkdtemp(prefix="campaign-"))
    try:
        results: dict[str, TrialResult] = {}
        todo: dict[str, list[str]] = {}  # drive settings (as JSON) -> variants to run on it
        for variant in variants:
            out = work / variant / f"seed_{seed:03d}"
            if keep_dir and (out / "summary.json").exists():
                results[variant] = trial_result(out, scenario.name, variant, seed)
            else:
                todo.setdefault(drive_key(variant), []).append(variant)
        for key, group in todo.items():
            drive = None if drives is None else drives.get(key)
            results.update(_drive_trials(scenario, group, seed, work, bool(keep_dir), drive))
        return [results[v] for v in variants]
    finally:
        if not keep_dir:
            shutil.rmtree(work, ignore_errors=True)


def drive_key(variant: str) -> str:
    """What a variant's drive depends on (its drive settings, as sorted JSON): variants
    with equal keys share one drive of the car."""
    return json.dumps(drive_settings(variant_overrides(variant)), sort_keys=True, default=str)


def _drive_trials(
    scenario: Scenario, variants: list[str], seed: int, work: Path, keep: bool, drive: str | None
) -> dict[str, TrialResult]:
    """One drive of ``scenario`` with the first variant's drive settings, every variant's
    filter on it; a trial's wall time is its drive's (as its summary says)."""
    from vehiclesim.pipeline import run_filters  # the heavy part, in the worker

    ride = drive_settings(variant_overrides(variants[0]))
    sc = with_overrides(scenario, **ride) if ride else scenario
    folders = {v: work / v / f"seed_{seed:03d}" for v in variants}
    filters = [
        ({k: x for k, x in variant_overrides(v).items() if k not in ride}, folders[v])
        for v in variants
    ]
    t0 = time.perf_counter()
    try:
        outcomes: list[object] = list(
            run_filters(
                sc,
                filters,
                seed,
                record=False,
                # a kept drive keeps its physics truth and its sensor log: what an
                # information limit, a truth replay or a log replay of it needs later
                save_physics_truth=keep,
                truth_replay=drive,
                sensor_logs="parquet" if keep else None,
                # the campaign's workers have the CPUs already
                physics_process=False,
            )
        )
    except Exception as err:  # a failed drive is a result, not the end of the campaign
        outcomes = [err] * len(variants)
    wall = time.perf_counter() - t0
    return {
        v: (
            failed_result(scenario.name, v, seed, wall, outcome)
            if isinstance(outcome, BaseException)
            else trial_result(folders[v], scenario.name, v, seed)
        )
        for v, outcome in zip(variants, outcomes, strict=True)
    }


def _decimate(t: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the first sample in each 1/rate_hz bin, and the last sample."""
    bins = np.floor(t * rate_hz + 1e-9)
    keep = np.nonzero(np.diff(bins, prepend=-1.0))[0]
    if len(t) and keep[-1] != len(t) - 1:
        keep = np.append(keep, len(t) - 1)
    return keep


def _number(x: object) -> float:
    return math.nan if x is None else float(x)  # type: ignore[arg-type]
