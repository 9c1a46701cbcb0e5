"""A campaign's results on disk: one row per trial, histories, statistics.

Under the campaign folder: ``trials.parquet`` and ``trials.csv`` (the same rows, see
:mod:`vehiclesim.analysis.trials`), rewritten atomically after every seed so an
interrupted campaign keeps what it finished and resumes from it; ``histories/`` one
``.npz`` a trial (t, err, sigma: E N U arcmin at 1 Hz); ``statistics.json`` the numbers
over seeds per scenario and variant (:func:`statistics`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from align.kalman import chi2_quantile
from vehiclesim.analysis.trials import TrialResult

TABLE = "trials.parquet"
TABLE_CSV = "trials.csv"
HISTORIES = "histories"
STATISTICS = "statistics.json"
KEY = ("scenario", "variant", "seed")


def history_path(root: Path, scenario: str, variant: str, seed: int) -> Path:
    return root / HISTORIES / scenario / variant / f"seed_{seed:03d}.npz"


class CampaignTable:
    """The rows of one campaign folder; :meth:`add` stores a seed's results at once."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / TABLE
        self.rows: list[dict[str, Any]] = pq.read_table(path).to_pylist() if path.exists() else []

    def done(self) -> set[tuple[str, str, int]]:
        """Keys (scenario, variant, seed) of the trials already stored."""
        return {(r["scenario"], r["variant"], int(r["seed"])) for r in self.rows}

    def add(self, results: Iterable[TrialResult]) -> None:
        for res in results:
            r = res.row
            np.savez(
                _mkdirs(history_path(self.root, r["scenario"], r["variant"], r["seed"])),
                t=res.t,
                err=res.err,
                sigma=res.sigma,
                P=res.P,
            )
            self.rows = [x for x in self.rows if _key(x) != _key(r)] + [r]
        self._write()

    def _write(self) -> None:
        rows = sorted(self.rows, key=_key)
        table = pa.Table.from_pylist(rows, schema=_schema(rows))
        for name, write in ((TABLE, pq.write_table), (TABLE_CSV, pa_csv.write_csv)):
            tmp = self.root / f".{name}.tmp"
            write(table, tmp)
            os.replace(tmp, self.root / name)


def _key(row: dict[str, Any]) -> tuple[str, str, int]:
    return (row["scenario"], row["variant"], int(row["seed"]))


def _mkdirs(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _schema(rows: Sequence[dict[str, Any]]) -> pa.Schema:
    """Columns in first-seen order; a column a scenario lacks (another sensor's scale
    factor) is null there. A column is text if any value is, else float64 if any value
    is a float (NaN kept), else int64, else bool."""
    kinds: dict[str, set[type]] = {}
    for r in rows:
        for k, v in r.items():
            kinds.setdefault(k, set())
            if v is not None:
                kinds[k].add(bool if isinstance(v, bool | np.bool_) else type(v))
    fields = []
    for k, seen in kinds.items():
        if any(issubclass(t, str) for t in seen) or not seen:
            kind = pa.string()
        elif any(issubclass(t, float | np.floating) for t in seen):
            kind = pa.float64()
        elif seen == {bool}:
            kind = pa.bool_()
        else:
            kind = pa.int64()
        fields.append((k, kind))
    return pa.schema(fields)


# --- numbers over seeds ---------------------------------------------------------------


def chi2_band(dof: int, n: int, p: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average of n chi-square(dof) draws."""
    k = dof * n
    return chi2_quantile((1 - p) / 2, k) / n, chi2_quantile((1 + p) / 2, k) / n


def statistics(
    rows: Sequence[dict[str, Any]], root: Path | None = None
) -> dict[str, dict[str, Any]]:
    """Per scenario and variant: trials; RMS, mean and max of the final error, mean sigma,
    RMS over sigma (E, N, U, arcmin); mean NEES and its 95 % band; per state, over the
    trials that estimated it, the RMS and mean error, mean sigma, their ratio, the
    fraction of (seed, update) samples inside 3 sigma and the trials that warned, and the
    status counts over all trials; median times to
    converge; mean rejected updates by measurement; median wall time. With ``root`` (the
    histories): the fraction of (seed, time) samples inside 3 sigma per axis and of the
    time the seed-averaged NEES spent inside its band."""
    out: dict[str, dict[str, Any]] = {}
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["variant"]), []).append(r)
    for (scenario, variant), all_rs in sorted(groups.items()):
        rs = [r for r in all_rs if not r.get("failure")]
        s: dict[str, Any] = {"failed": len(all_rs) - len(rs)}
        if rs:
            s.update(_group_statistics(rs))
            if root is not None:
                s.update(_history_statistics(root, rs))
        out.setdefault(scenario, {})[variant] = s
    return out


def _history_statistics(root: Path, rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    hist = [np.load(history_path(root, r["scenario"], r["variant"], int(r["seed"]))) for r in rs]
    m = min(len(h["t"]) for h in hist)
    err = np.stack([h["err"][:m] for h in hist])  # (seeds, time, 3)
    sig = np.stack([h["sigma"][:m] for h in hist])
    P = np.stack([h["P"][:m] for h in hist])
    nees = np.einsum("sti,sti->st", err, np.linalg.solve(P, err[..., None])[..., 0])
    lo, hi = chi2_band(3, len(rs))
    mean_nees = nees.mean(axis=0)
    inside = np.mean(np.abs(err) <= 3.0 * sig, axis=(0, 1))
    return {
        "inside_3sigma_fraction": dict(
            zip(("east", "north", "up"), map(float, inside), strict=True)
        ),
        "nees_time_inside_band_fraction": float(np.mean((mean_nees >= lo) & (mean_nees <= hi))),
    }


def _group_statistics(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    def col(name: str) -> np.ndarray:
        return np.array([_float(r.get(name)) for r in rs])

    s: dict[str, Any] = {"trials": len(rs), "seeds": sorted(int(r["seed"]) for r in rs)}
    for axis in ("east", "north", "up"):
        e, sig = col(f"error_{axis}_arcmin"), col(f"sigma_{axis}_arcmin")
        rms = float(np.sqrt(np.nanmean(e**2)))
        s[axis] = {
            "error_rms_arcmin": rms,
            "error_mean_arcmin": float(np.nanmean(e)),
            "error_max_abs_arcmin": float(np.nanmax(np.abs(e))),
            "sigma_mean_arcmin": float(np.nanmean(sig)),
            "rms_over_sigma": rms / float(np.nanmean(sig)),
        }
    lo, hi = chi2_band(3, len(rs))
    s["nees_mean"] = float(np.nanmean(col("nees")))
    s["nees_band_95"] = [lo, hi]
    states = sorted({k[: -len("_status")] for r in rs for k in r if k.endswith("_status") and r[k]})
    s["states"] = {}
    for name in states:
        est = [r for r in rs if r.get(f"{name}_status") == "estimated"]
        e = np.array([_float(r.get(f"{name}_error")) for r in est])
        sig = np.array([_float(r.get(f"{name}_sigma")) for r in est])
        inside = np.array([_float(r.get(f"{name}_inside_3sigma")) for r in est])
        rms = _nan_rms(e)
        mean_sig = _nan_mean(sig)
        s["states"][name] = {
            "estimated_in": len(est),
            "error_rms": rms,
            "error_mean": _nan_mean(e),
            "sigma_mean": mean_sig,
            "rms_over_sigma": rms / mean_sig if mean_sig > 0 else math.nan,
            # equal-length runs: the mean of the per-run fractions is the (seed, update) one
            "inside_3sigma_fraction": _nan_mean(inside),
            "warned": sum(bool(r.get(f"{name}_warning")) for r in est),
            "status": {
                st: sum(r.get(f"{name}_status") == st for r in rs)
                for st in sorted({r.get(f"{name}_status") for r in rs if r.get(f"{name}_status")})
            },
        }
    s["t_converge_tilt_s_median"] = nanmedian(col("t_converge_tilt_s"))
    s["t_converge_up_s_median"] = nanmedian(col("t_converge_up_s"))
    s["never_converged"] = {
        "tilt": int(np.isnan(col("t_converge_tilt_s")).sum()),
        "up": int(np.isnan(col("t_converge_up_s")).sum()),
    }
    s["rejected_mean"] = {
        k[len("rejected_") :]: float(np.mean(col(k))) for k in rs[0] if k.startswith("rejected_")
    }
    for k in ("slides", "constraint_lockouts"):
        if k in rs[0]:
            s[f"{k}_mean"] = float(np.mean(col(k)))
    s["wall_time_s_median"] = float(np.median(col("wall_time_s")))
    return s


def write_statistics(root: Path, rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    stats = statistics(rows, root)
    tmp = root / f".{STATISTICS}.tmp"
    tmp.write_text(json.dumps(_json_safe(stats), indent=2) + "\n")
    os.replace(tmp, root / STATISTICS)
    return stats


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _nan_mean(x: np.ndarray) -> float:
    """Mean ignoring nan; nan when nothing is left (no warning)."""
    ok = x[~np.isnan(x)]
    return float(np.mean(ok)) if len(ok) else math.nan


def _nan_rms(x: np.ndarray) -> float:
    ok = x[~np.isnan(x)]
    return float(np.sqrt(np.mean(ok**2))) if len(ok) else math.nan


def _float(x: object) -> float:
    return math.nan if x is None else float(x)  # type: ignore[arg-type]


def nanmedian(x: np.ndarray) -> float:
    """Median ignoring nan; nan when nothing is left."""
    ok = x[~np.isnan(x)]
    return float(np.median(ok)) if len(ok) else math.nan
