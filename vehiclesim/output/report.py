"""Paper-style PNG figures from finished runs (matplotlib, headless Agg backend).

Each run folder holds ``alignment.csv`` (written by the runner at the filter update
rate) and ``summary.json``. Columns of ``alignment.csv`` (an empty cell = no value):

=====================================  ========  ========================================
``t``                                  s         simulated time
``err_e, err_n, err_u``                arcmin    true residual SINS attitude error (E, N, U)
``sigma_e, sigma_n, sigma_u``          arcmin    the filter's 1 sigma of that error
``alpha_{x,y,z}``                      arcmin    installation angle estimates (b against m)
``alpha_sigma_{x,y,z}``                arcmin    their 1 sigma
``alpha_true_{x,y,z}``                 arcmin    true installation angles
``dk, dk_sigma, dk_true``              -         radar scale factor error
``eps_{x,y,z}`` (+ ``_sigma_``/``_true_``)  deg/h  gyro drift
``nabla_{x,y,z}`` (+ ``_sigma_``/``_true_``)  micro-g  accelerometer bias
``rejected_total``                     count     measurement updates rejected so far
=====================================  ========  ========================================

Several runs are overlaid, labelled by what differs between them (e.g. "with
constraint" / "without constraint" from the summary flags), else by folder name.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: no display on CI or here
import matplotlib.pyplot as plt
import numpy as np

from vehiclesim.output.summary import RunSummary
from vehiclesim.output.table import FILE_NAME as TABLE_FILE
from vehiclesim.output.table import read_alignment_table

SUMMARY_JSON = "summary.json"

_ENU = (("e", "East"), ("n", "North"), ("u", "Up"))
_XYZ = ("x", "y", "z")
_RUN_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


@dataclass
class Run:
    """One run folder: its columns (name -> (N,) float array, NaN where empty), summary."""

    folder: Path
    columns: dict[str, np.ndarray]
    summary: RunSummary
    label: str = ""

    def col(self, name: str) -> np.ndarray:
        """Column ``name``; all NaN if the run has no such column."""
        c = self.columns.get(name)
        return c if c is not None else np.full(len(self.columns["t"]), np.nan)

    def has(self, name: str) -> bool:
        c = self.columns.get(name)
        return c is not None and bool(np.isfinite(c).any())


def load_run(folder: Path) -> Run:
    folder = Path(folder)
    csv_path = folder / TABLE_FILE
    if not csv_path.exists():
        raise FileNotFoundError(f"{folder}: no {TABLE_FILE} (is this a run folder?)")
    summary_path = folder / SUMMARY_JSON
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return Run(folder, read_alignment_table(csv_path), summary)


def _describe(key: str, value: Any) -> str:
    names = {
        "nhc": "constraint",
        "attitude_difference": "attitude difference",
        "velocity_difference": "velocity difference",
        "baro": "baro",
        "ideal_sensors": "ideal sensors",
    }
    if key.startswith("flags."):
        flag = key.removeprefix("flags.").removeprefix("use_")
        name = names.get(flag, flag.replace("_", " "))
        return f"{'with' if value else 'without'} {name}"
    if key == "aiding":
        return f"{value} aiding"
    if key == "seed":
        return f"seed {value}"
    return str(value)


def run_labels(runs: list[Run]) -> list[str]:
    """Labels that tell overlaid runs apart, from the summary fields that differ."""
    if len(runs) == 1:
        s = runs[0].summary
        return [str(s.get("scenario") or runs[0].folder.name)]
    keyed: list[dict[str, Any]] = []
    for r in runs:
        k: dict[str, Any] = {
            "scenario": r.summary.get("scenario"),
            "aiding": r.summary.get("aiding"),
            "seed": r.summary.get("seed"),
        }
        for f, v in (r.summary.get("flags") or {}).items():
            k[f"flags.{f}"] = v
        keyed.append(k)
    keys = sorted({k for d in keyed for k in d})
    differing = [k for k in keys if len({repr(d.get(k)) for d in keyed}) > 1]
    labels = [", ".join(_describe(k, d.get(k)) for k in differing) for d in keyed]
    if not all(labels) or len(set(labels)) < len(labels):
        labels = [
            f"{lab} ({r.folder.name})" if lab else r.folder.name
            for lab, r in zip(labels, runs, strict=False)
        ]
    return labels


def _scenario_title(runs: list[Run]) -> str:
    names = sorted({str(r.summary.get("scenario") or r.folder.name) for r in runs})
    return ", ".join(names)


def _steady_limits(runs: list[Run], key: str) -> tuple[float, float] | None:
    """y limits that show the second half of the runs: the error and its 3 sigma."""
    vals = []
    for r in runs:
        t = r.col("t")
        half = t >= t[0] + 0.5 * (t[-1] - t[0]) if t.size else np.zeros(0, bool)
        for name, k in ((f"err_{key}", 1.0), (f"sigma_{key}", 3.0)):
            v = np.abs(r.col(name)[half]) * k
            vals.append(v[np.isfinite(v)])
    v = np.concatenate(vals) if vals else np.zeros(0)
    if v.size == 0:
        return None
    m = 1.15 * float(v.max())
    return (-m, m) if m > 0 else None


def _misalignment_figure(runs: list[Run], path: Path, zoom: bool) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True, constrained_layout=True)
    for ax, (key, name) in zip(axes, _ENU, strict=False):
        for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
            t = r.col("t")
            s3 = 3.0 * r.col(f"sigma_{key}")
            if r.has(f"sigma_{key}"):
                ax.fill_between(t, -s3, s3, color=color, alpha=0.12, linewidth=0)
                ax.plot(t, s3, color=color, lw=0.8, ls="--")
                ax.plot(t, -s3, color=color, lw=0.8, ls="--", label=f"{r.label}: filter ±3σ")
            if r.has(f"err_{key}"):
                ax.plot(t, r.col(f"err_{key}"), color=color, lw=1.3, label=f"{r.label}: error")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} error [arcmin]")
        ax.grid(True, alpha=0.3)
        if zoom and (lim := _steady_limits(runs, key)) is not None:
            ax.set_ylim(*lim)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    what = "steady state (second half scaled)" if zoom else "whole run"
    fig.suptitle(
        f"Misalignment estimation error (true residual SINS attitude error), {what}\n"
        f"scenario: {_scenario_title(runs)}; shaded: the filter's ±3σ"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _estimate_figure(
    runs: list[Run],
    path: Path,
    rows: list[tuple[str, str]],
    title: str,
    zoom: bool = True,
) -> Path | None:
    """Estimate with its ±3 sigma band and the truth, one subplot per (column, y label);
    rows whose column no run has are left out. ``zoom``: y scaled to the second half."""
    rows = [r for r in rows if any(run.has(r[0]) for run in runs)]
    if not rows:
        return None
    fig, axes = plt.subplots(
        len(rows), 1, figsize=(9, 2.6 * len(rows) + 1), sharex=True, constrained_layout=True
    )
    axes = np.atleast_1d(axes)
    for ax, (col, ylabel) in zip(axes, rows, strict=False):
        sig_col, true_col = _sigma_truth_names(col)
        truths = [r.col(true_col) for r in runs if r.has(true_col)]
        # One black truth line when all runs share it (the usual case: same scenario).
        shared_truth = len(truths) == len(runs) and all(
            np.allclose(x[np.isfinite(x)][:1], truths[0][np.isfinite(truths[0])][:1])
            for x in truths
        )
        late: list[np.ndarray] = []
        for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
            t = r.col("t")
            half = t >= t[0] + 0.5 * (t[-1] - t[0])
            est = r.col(col)
            s3 = 3.0 * r.col(sig_col) if r.has(sig_col) else np.zeros_like(est)
            if r.has(sig_col):
                ax.fill_between(t, est - s3, est + s3, color=color, alpha=0.15, linewidth=0)
            ax.plot(t, est, color=color, lw=1.3, label=f"{r.label}: estimate (±3σ shaded)")
            late += [(est - s3)[half], (est + s3)[half]]
            if r.has(true_col):
                late.append(r.col(true_col)[half])
                if not shared_truth:
                    ax.plot(
                        t, r.col(true_col), color=color, lw=1.2, ls="--", label=f"{r.label}: truth"
                    )
        if shared_truth:
            ax.plot(runs[0].col("t"), truths[0], color="k", lw=1.2, ls="--", label="truth")
        v = np.concatenate(late)
        v = v[np.isfinite(v)]
        if zoom and v.size:
            # Scale to the second half: the start is the prior, the end is the result.
            lo, hi = float(v.min()), float(v.max())
            pad = 0.15 * max(hi - lo, 1e-12)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    what = "y scaled to the second half of the run" if zoom else "whole run"
    fig.suptitle(f"{title} ({what})\nscenario: {_scenario_title(runs)}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _sigma_truth_names(col: str) -> tuple[str, str]:
    if col == "dk":
        return "dk_sigma", "dk_true"
    base, axis = col.rsplit("_", 1)
    return f"{base}_sigma_{axis}", f"{base}_true_{axis}"


def _rejected_figure(runs: list[Run], path: Path) -> Path | None:
    if not any(r.has("rejected_total") for r in runs):
        return None
    fig, ax = plt.subplots(figsize=(9, 3), constrained_layout=True)
    for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
        ax.step(r.col("t"), r.col("rejected_total"), where="post", color=color, label=r.label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rejected updates (cumulative)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Measurement updates rejected by the gate; scenario: {_scenario_title(runs)}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_report(run_dirs: list[Path], out_dir: Path) -> list[Path]:
    """Write the figures for the runs in ``run_dirs`` (overlaid) into ``out_dir``;
    returns the PNG paths written:

    - ``misalignment_error.png``: E, N, U error against time, whole run (paper Fig. 3/6).
    - ``misalignment_error_steady.png``: the same scaled to the second half (Fig. 4/7).
    - ``installation_angles.png``: x, y, z estimates with truth (Fig. 8).
    - ``sensor_errors.png``: radar scale factor, gyro drift, accelerometer bias.
    - ``rejected_updates.png``: cumulative gate rejections (if recorded).
    """
    if not run_dirs:
        raise ValueError("make_report needs at least one run folder")
    runs = [load_run(Path(d)) for d in run_dirs]
    for r, lab in zip(runs, run_labels(runs), strict=False):
        r.label = lab
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [
        _misalignment_figure(runs, out_dir / "misalignment_error.png", zoom=False),
        _misalignment_figure(runs, out_dir / "misalignment_error_steady.png", zoom=True),
    ]
    inst = [(f"alpha_{a}", f"installation {a} [arcmin]") for a in _XYZ]
    p = _estimate_figure(
        runs,
        out_dir / "installation_angles.png",
        inst,
        "Installation angle estimates (IMU b against vehicle m) and truth",
    )
    written.append(p)
    sensor = [("dk", "radar scale factor error [-]")]
    sensor += [(f"eps_{a}", f"gyro drift {a} [deg/h]") for a in _XYZ]
    sensor += [(f"nabla_{a}", f"accel bias {a} [µg]") for a in _XYZ]
    written.append(
        _estimate_figure(
            runs, out_dir / "sensor_errors.png", sensor, "Sensor error estimates and truth"
        )
    )
    written.append(_rejected_figure(runs, out_dir / "rejected_updates.png"))
    return [p for p in written if p is not None]
