"""summary.json of a run: what a person (or a CI check) reads first.

Inputs are SI (radians, rad/s, dimensionless); the summary reports the units the paper
uses, named in the keys: arcmin for angles, deg/h for gyro drift, micro-g for
accelerometer bias, ppm for the radar scale factor. A quantity that does not exist (no
truth when aligning a recorded log) is ``null``. Every number is checked to be finite.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from align import __version__
from align.units import MPS2_TO_UG, RAD_TO_ARCMIN, RADPS_TO_DEGPH

SCHEMA_VERSION = 1


Axes = dict[str, float | None]  # east/north/up or x/y/z -> value in the key's unit


class EstimateTriplet(TypedDict):
    estimate: Axes
    sigma: Axes
    truth: Axes


class ScalarTriplet(TypedDict):
    estimate: float | None
    sigma: float | None
    truth: float | None


class RunSummary(TypedDict, total=False):
    """``summary.json``; units in the key names, ``None`` where a quantity does not exist."""

    schema_version: int
    version: str
    created_utc: str
    scenario: str
    seed: int | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float | None
    aiding: str | None
    flags: dict[str, bool]
    misalignment_error_arcmin: Axes
    misalignment_sigma_arcmin: Axes
    installation_angle_arcmin: EstimateTriplet
    rejected_updates: dict[str, int]
    rejected_updates_total: int
    accepted_updates: dict[str, int]
    sensor_faults: int
    sensor_fault_kinds: dict[str, int]
    radar_scale_factor_ppm: ScalarTriplet
    gyro_drift_deg_per_h: EstimateTriplet
    accel_bias_ug: EstimateTriplet
    misalignment_steady_state_std_arcmin: Axes
    steady_state_window_s: float
    misalignment_within_3sigma_fraction: Axes
    status: str  # "ok", or "failed" with the reasons in failures
    failures: list[str]
    covariance_health: dict[str, float]  # max_asymmetry, min_correlation_eigenvalue
    health: dict[str, Any]  # test ratios and vibration metrics, see health_summary
    ideal_sensors: bool
    source: str
    log_issues: list[str]


def _vec(x: np.ndarray | None, keys: tuple[str, ...], scale: float) -> dict[str, float | None]:
    if x is None:
        return dict.fromkeys(keys)
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size != len(keys):
        raise ValueError(f"expected {len(keys)} values for {keys}, got shape {np.shape(x)}")
    return {
        k: (float(v * scale) if math.isfinite(v) else None) for k, v in zip(keys, a, strict=False)
    }


_ENU = ("east", "north", "up")
_XYZ = ("x", "y", "z")


def _triplet(
    est: np.ndarray | None, sigma: np.ndarray | None, true: np.ndarray | None, scale: float
) -> EstimateTriplet:
    return {
        "estimate": _vec(est, _XYZ, scale),
        "sigma": _vec(sigma, _XYZ, scale),
        "truth": _vec(true, _XYZ, scale),
    }


def _scalar(x: float | None, scale: float = 1.0) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x) * scale


def steady_state_std(t: np.ndarray, err: np.ndarray, window_s: float) -> np.ndarray:
    """Standard deviation of ``err`` (N, k) over the last ``window_s`` seconds of ``t``
    (N,), ignoring non-finite rows; (k,) array, NaN where fewer than 2 samples."""
    t = np.asarray(t, dtype=np.float64)
    err = np.asarray(err, dtype=np.float64).reshape(len(t), -1)
    sel = (t >= t[-1] - window_s) if t.size else np.zeros(0, bool)
    out = np.full(err.shape[1], np.nan)
    for j in range(err.shape[1]):
        v = err[sel, j]
        v = v[np.isfinite(v)]
        if v.size >= 2:
            out[j] = v.std(ddof=1)
    return out


def within_bound_fraction(err: np.ndarray, sigma: np.ndarray, k: float = 3.0) -> np.ndarray:
    """Fraction of rows where ``|err| <= k sigma``, per column of (N, m) arrays,
    counting only rows where both are finite; NaN for a column with no such row."""
    err = np.asarray(err, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    ok = np.isfinite(err) & np.isfinite(sigma)
    inside = (np.abs(err) <= k * sigma) & ok
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, inside.sum(axis=0) / np.maximum(n, 1), np.nan)


def longest_stretch_over(
    t: np.ndarray, ratio: np.ndarray, limit: float = 1.0
) -> tuple[float, float | None]:
    """(duration s, start time s) of the longest stretch with ``ratio`` above ``limit``;
    (0.0, None) if it never was. A stretch runs from its first value above the limit to the
    next value at or below it (non-finite values, instants without an update, neither
    start nor end one), or to the last value if the run ends in it."""
    best, best_t0 = 0.0, None
    t0 = None
    last = math.nan
    for ti, r in zip(np.asarray(t, float).tolist(), np.asarray(ratio, float).tolist(), strict=True):
        if not math.isfinite(r):
            continue
        if r > limit:
            if t0 is None:
                t0 = ti
            last = ti
        elif t0 is not None:
            if ti - t0 > best or best_t0 is None:
                best, best_t0 = ti - t0, t0
            t0 = None
    if t0 is not None and (last - t0 > best or best_t0 is None):
        best, best_t0 = last - t0, t0
    return float(best), best_t0


def health_summary(
    t: np.ndarray,
    ratios: Mapping[str, np.ndarray],
    updates: Mapping[str, int],
    over_half: Mapping[str, int],
    over_one: Mapping[str, int],
    vibration: np.ndarray,
    vibration_tau_s: float,
) -> dict[str, Any]:
    """The ``health`` section: per measurement that had updates, its test ratio (NIS /
    gate, :mod:`align.health`) max and mean over the estimates ``t`` (N,) s where it had
    one (``ratios[name]`` (N,), NaN elsewhere), the fraction of all its updates above 0.5
    and above 1, and the longest stretch above 1 (s, and when it began); the vibration
    metrics (N, 3) mean and max, in the units of their keys."""
    tr: dict[str, Any] = {}
    for name, n in updates.items():
        if n <= 0:
            continue
        r = np.asarray(ratios.get(name, ()), float)
        r_ok = r[np.isfinite(r)]
        longest, start = longest_stretch_over(t, r, 1.0) if r.size else (0.0, None)
        tr[name] = {
            "updates": int(n),
            "max": float(r_ok.max()) if r_ok.size else None,
            "mean": float(r_ok.mean()) if r_ok.size else None,
            "over_0_5_fraction": over_half.get(name, 0) / n,
            "over_1_fraction": over_one.get(name, 0) / n,
            "longest_over_1_s": longest,
            "longest_over_1_from_s": start,
        }
    vib: dict[str, Any] = {"time_constant_s": float(vibration_tau_s)}
    v = np.asarray(vibration, float).reshape(-1, 3)
    for j, key in enumerate(("coning_rad2", "hf_delta_angle_rad", "hf_delta_velocity_mps")):
        col = v[np.isfinite(v[:, j]), j]
        vib[key] = {
            "mean": float(col.mean()) if col.size else None,
            "max": float(col.max()) if col.size else None,
        }
    return {"test_ratio": tr, "vibration": vib}


def build_summary(
    *,
    scenario: str,
    seed: int | None,
    sim_time_s: float,
    wall_time_s: float,
    misalignment_error_rad: np.ndarray | None,
    misalignment_sigma_rad: np.ndarray,
    installation_estimate_rad: np.ndarray,
    installation_sigma_rad: np.ndarray,
    installation_truth_rad: np.ndarray | None,
    rejected_updates: Mapping[str, int],
    accepted_updates: Mapping[str, int] | None = None,
    aiding: str | None = None,
    flags: Mapping[str, bool] | None = None,
    sensor_faults: int = 0,
    radar_scale_factor: tuple[float | None, float | None, float | None] | None = None,
    gyro_drift_radps: tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None] | None = None,
    accel_bias_mps2: tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None] | None = None,
    error_history: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    steady_state_window_s: float = 100.0,
    extra: Mapping[str, Any] | None = None,
) -> RunSummary:
    """The summary dict (JSON-ready, validated).

    Angles in rad: ``misalignment_error_rad`` (3,) E, N, U true residual SINS attitude
    error at the end (None without truth), ``misalignment_sigma_rad`` (3,) the filter's
    1 sigma; installation angles (3,) about x, y, z of b against m.
    ``radar_scale_factor``, ``gyro_drift_radps`` (rad/s, b frame) and
    ``accel_bias_mps2`` (m/s^2, b frame) are (estimate, sigma, truth) triples.
    ``error_history`` = (t (N,) s, err (N, 3) rad, sigma (N, 3) rad) adds the steady-state
    standard deviation over the last ``steady_state_window_s`` and the fraction of time the
    error stayed inside the filter's 3 sigma (consistency).
    ``flags``: alignment switches, e.g. ``{"nhc": True, "attitude_difference": True}``.
    """
    out: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "version": __version__,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "scenario": scenario,
        "seed": seed,
        "sim_time_s": float(sim_time_s),
        "wall_time_s": float(wall_time_s),
        "real_time_factor": (float(sim_time_s) / wall_time_s) if wall_time_s > 0 else None,
        "aiding": aiding,
        "flags": {k: bool(v) for k, v in (flags or {}).items()},
        "misalignment_error_arcmin": _vec(misalignment_error_rad, _ENU, RAD_TO_ARCMIN),
        "misalignment_sigma_arcmin": _vec(misalignment_sigma_rad, _ENU, RAD_TO_ARCMIN),
        "installation_angle_arcmin": _triplet(
            installation_estimate_rad, installation_sigma_rad, installation_truth_rad, RAD_TO_ARCMIN
        ),
        "rejected_updates": {k: int(v) for k, v in rejected_updates.items()},
        "rejected_updates_total": int(sum(rejected_updates.values())),
        "sensor_faults": int(sensor_faults),
    }
    if accepted_updates is not None:
        out["accepted_updates"] = {k: int(v) for k, v in accepted_updates.items()}
    if radar_scale_factor is not None:
        e, s, tr = radar_scale_factor
        out["radar_scale_factor_ppm"] = {
            "estimate": _scalar(e, 1e6),
            "sigma": _scalar(s, 1e6),
            "truth": _scalar(tr, 1e6),
        }
    if gyro_drift_radps is not None:
        out["gyro_drift_deg_per_h"] = _triplet(*gyro_drift_radps, RADPS_TO_DEGPH)
    if accel_bias_mps2 is not None:
        out["accel_bias_ug"] = _triplet(*accel_bias_mps2, MPS2_TO_UG)
    if error_history is not None:
        t, err, sigma = error_history
        if len(t):
            std = steady_state_std(t, err, steady_state_window_s)
            out["misalignment_steady_state_std_arcmin"] = _vec(std, _ENU, RAD_TO_ARCMIN)
            out["steady_state_window_s"] = float(steady_state_window_s)
            frac = within_bound_fraction(err, sigma, 3.0)
            out["misalignment_within_3sigma_fraction"] = _vec(frac, _ENU, 1.0)
    if extra:
        for k, v in extra.items():
            if k in out:
                raise ValueError(f"extra key {k!r} would overwrite a summary field")
            out[k] = v
    return validate(out)


def validate(data: Any, where: str = "summary") -> Any:
    """Return ``data`` with numpy scalars turned into Python ones; raise ValueError
    naming the key if a number is not finite or a value is not JSON-representable."""
    if isinstance(data, Mapping):
        return {str(k): validate(v, f"{where}.{k}") for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [validate(v, f"{where}[{i}]") for i, v in enumerate(data)]
    if isinstance(data, np.ndarray):
        return validate(data.tolist(), where)
    if data is None or isinstance(data, bool | str):
        return data
    if isinstance(data, np.bool_):
        return bool(data)
    if isinstance(data, int | np.integer):
        return int(data)
    if isinstance(data, float | np.floating):
        if not math.isfinite(float(data)):
            raise ValueError(f"{where} = {data}: numbers in a summary must be finite (or null)")
        return float(data)
    raise ValueError(f"{where}: {type(data).__name__} is not JSON-representable")


def write_json_atomic(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as JSON so a reader sees the old file or the new one, never half:
    a temporary file in the same directory, fsync, then ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(validate(data), indent=2, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def read_summary(path: str | Path) -> RunSummary:
    """Load a summary.json."""
    return json.loads(Path(path).read_text(encoding="utf-8"))
