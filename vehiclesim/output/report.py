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
``dk, dk_sigma, dk_true``              -         the aiding sensor's scale factor error
``eps_{x,y,z}`` (+ ``_sigma_``/``_true_``)  deg/h  gyro drift
``nabla_{x,y,z}`` (+ ``_sigma_``/``_true_``)  micro-g  accelerometer bias
``rejected_total``                     count     measurement updates rejected so far
=====================================  ========  ========================================

Several runs are overlaid, labelled by what differs between them (e.g. "with
constraint" / "without constraint" from the summary flags), else by folder name.

Which estimates to trust: every state's subplot gives the verdict of
:func:`vehiclesim.output.run_folder.state_status` (not estimated, unobserved, inside or
outside its 3 sigma) and shades the stretches where the estimate was more than 3 sigma
from the truth.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: no display on CI or here
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from vehiclesim.output.run_folder import (
    Run,
    load_run,
    run_labels,
    scenario_title,
    sensor_name,
    sigma_truth_names,
    state_key,
    state_rows,
    state_status,
    truth_label,
)

_ENU = (("e", "East"), ("n", "North"), ("u", "Up"))
_RUN_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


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
    """``zoom``: signed error, y scaled to the second half (the settled error); otherwise
    the absolute error and the 3 sigma on a log scale, so the start-up transient and the
    settled arcminute both read."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True, constrained_layout=True)
    for ax, (key, name) in zip(axes, _ENU, strict=False):
        for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
            t = r.col("t")
            s3 = 3.0 * r.col(f"sigma_{key}")
            err = r.col(f"err_{key}")
            if zoom:
                if r.has(f"sigma_{key}"):
                    ax.fill_between(t, -s3, s3, color=color, alpha=0.12, linewidth=0)
                    ax.plot(t, s3, color=color, lw=0.8, ls="--")
                    ax.plot(t, -s3, color=color, lw=0.8, ls="--", label=f"{r.label}: filter ±3σ")
                if r.has(f"err_{key}"):
                    ax.plot(t, err, color=color, lw=1.3, label=f"{r.label}: error")
                continue
            if r.has(f"sigma_{key}"):
                ax.plot(t, s3, color=color, lw=1.0, ls="--", label=f"{r.label}: filter 3σ")
            if r.has(f"err_{key}"):
                ax.plot(t, np.abs(err), color=color, lw=1.1, label=f"{r.label}: |error|")
                _shade_outside(ax, t, np.abs(err) > s3, color="tab:red")
        if zoom:
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_ylabel(f"{name} error [arcmin]")
            if (lim := _steady_limits(runs, key)) is not None:
                ax.set_ylim(*lim)
        else:
            ax.set_yscale("log")
            ax.set_ylabel(f"|{name} error| [arcmin], log")
        ax.grid(True, alpha=0.3, which="both" if not zoom else "major")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if zoom:
        what = "steady state (y scaled to the second half)"
        note = "shaded: the filter's ±3σ"
    else:
        what = "whole run, log scale"
        note = "dashed: the filter's 3σ; red: the error outside it"
    fig.suptitle(
        f"Misalignment estimation error (true residual SINS attitude error), {what}\n"
        f"scenario: {scenario_title(runs)}; {note}"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _shade_outside(ax: Any, t: np.ndarray, outside: np.ndarray, color: str) -> None:
    """Shade the time spans where ``outside`` (N,) bool is true."""
    if not outside.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, outside.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color=color, alpha=0.12, linewidth=0)


_VERDICT_COLOR = {"not estimated": "0.4", "unobserved": "0.4"}


def _verdict_title(ax: Any, runs: list[Run], col: str, name: str) -> None:
    verdicts = [state_status(r, col) for r in runs]
    if len(runs) == 1:
        text = f"{name}: {verdicts[0]['text']}"
    else:
        text = f"{name}: " + "; ".join(
            f"{r.label} {v['text'].split(' (')[0]}" for r, v in zip(runs, verdicts, strict=True)
        )
    if any(v["outside"] for v in verdicts):
        color = "tab:red"
    else:
        color = _VERDICT_COLOR.get(verdicts[0]["status"], "k")
    ax.set_title(text, fontsize=9, color=color, loc="left")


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
        len(rows), 1, figsize=(9, 2.8 * len(rows) + 1), sharex=True, constrained_layout=True
    )
    axes = np.atleast_1d(axes)
    for ax, (col, ylabel) in zip(axes, rows, strict=False):
        sig_col, true_col = sigma_truth_names(col)
        scale = 1e6 if col == "dk" else 1.0  # the scale factor in ppm
        truths = [r.col(true_col) * scale for r in runs if r.has(true_col)]
        # One black truth line when all runs share it (the usual case: same scenario).
        shared_truth = len(truths) == len(runs) and all(
            np.allclose(x[np.isfinite(x)][:1], truths[0][np.isfinite(truths[0])][:1])
            for x in truths
        )
        late: list[np.ndarray] = []
        for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
            t = r.col("t")
            half = t >= t[0] + 0.5 * (t[-1] - t[0])
            est = r.col(col) * scale
            s3 = 3.0 * scale * r.col(sig_col) if r.has(sig_col) else np.zeros_like(est)
            if r.has(sig_col):
                ax.fill_between(t, est - s3, est + s3, color=color, alpha=0.15, linewidth=0)
            ax.plot(t, est, color=color, lw=1.3, label=f"{r.label}: estimate (±3σ shaded)")
            late += [(est - s3)[half], (est + s3)[half]]
            if r.has(true_col):
                true = r.col(true_col) * scale
                late.append(true[half])
                if state_status(r, col)["status"] == "estimated":
                    _shade_outside(ax, t, np.abs(est - true) > s3, color="tab:red")
                if not shared_truth:
                    label = f"{r.label}: {truth_label(r, col)}"
                    ax.plot(t, true, color=color, lw=1.2, ls="--", label=label)
        if shared_truth:
            label = truth_label(runs[0], col)
            ax.plot(runs[0].col("t"), truths[0], color="k", lw=1.2, ls="--", label=label)
        v = np.concatenate(late)
        v = v[np.isfinite(v)]
        if zoom and v.size:
            # Scale to the second half: the start is the prior, the end is the result.
            lo, hi = float(v.min()), float(v.max())
            pad = 0.15 * max(hi - lo, 1e-12)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(ylabel)
        _verdict_title(ax, runs, col, ylabel.split(" [")[0])
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    what = "y scaled to the second half of the run" if zoom else "whole run"
    fig.suptitle(
        f"{title} ({what})\nscenario: {scenario_title(runs)}; red shading: estimate more "
        "than 3σ from the truth"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rejected_figure(runs: list[Run], path: Path) -> Path | None:
    """When the gate rejected updates (a tick per rejection, the running count) and how
    many of each measurement (from the summary); says so when there were none."""
    if not any(r.has("rejected_total") for r in runs):
        return None
    fig, (ax, bars) = plt.subplots(
        1, 2, figsize=(10, 3.4), width_ratios=(3, 1), constrained_layout=True
    )
    total = 0
    for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
        t, n = r.col("t"), np.nan_to_num(r.col("rejected_total"))
        ax.step(t, n, where="post", color=color, label=f"{r.label}: {int(n.max())} rejected")
        new = np.flatnonzero(np.diff(np.r_[0.0, n]) > 0)
        ax.plot(t[new], n[new], "|", color=color, ms=10)
        total += int(n.max()) if n.size else 0
    kinds = sorted({k for r in runs for k in (r.summary.get("rejected_updates") or {})})
    width = 0.8 / max(len(runs), 1)
    for i, (r, color) in enumerate(zip(runs, _RUN_COLORS * 10, strict=False)):
        counts = [(r.summary.get("rejected_updates") or {}).get(k, 0) for k in kinds]
        bars.bar(np.arange(len(kinds)) + i * width, counts, width, color=color)
    bars.set_xticks(np.arange(len(kinds)) + 0.4 - width / 2, kinds, rotation=30, fontsize=8)
    bars.set_title("by measurement", fontsize=9)
    for a in (ax, bars):
        a.yaxis.set_major_locator(MaxNLocator(integer=True))
        a.set_ylim(bottom=0, top=max(1, a.get_ylim()[1]))
        a.grid(True, alpha=0.3, axis="y")
    if total == 0:
        ax.text(0.5, 0.5, "no update rejected", transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rejected updates [count]")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(
        f"Updates rejected by the innovation gate (tick: a rejection); "
        f"scenario: {scenario_title(runs)}",
        fontsize=10,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _state_figure(runs: list[Run], col: str, ylabel: str, path: Path) -> Path:
    """One state over the whole run: estimate, truth and ±3σ band, and below it the error
    over sigma against the ±3 lines (red shading: outside)."""
    sig_col, true_col = sigma_truth_names(col)
    scale = 1e6 if col == "dk" else 1.0
    fig, (ax, ax_r) = plt.subplots(
        2, 1, figsize=(9, 5.6), sharex=True, height_ratios=(3, 2), constrained_layout=True
    )
    for r, color in zip(runs, _RUN_COLORS * 10, strict=False):
        t, est, s = r.col("t"), r.col(col) * scale, r.col(sig_col) * scale
        ax.fill_between(t, est - 3 * s, est + 3 * s, color=color, alpha=0.15, linewidth=0)
        ax.plot(t, est, color=color, lw=1.3, label=f"{r.label}: estimate (±3σ shaded)")
        if r.has(true_col):
            true = r.col(true_col) * scale
            label = f"{r.label}: {truth_label(r, col)}"
            ax.plot(t, true, color=color, lw=1.2, ls="--", label=label)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = (est - true) / s
            ax_r.plot(t, ratio, color=color, lw=1.1, label=r.label)
            _shade_outside(ax_r, t, np.abs(ratio) > 3.0, color="tab:red")
    for y in (-3.0, 3.0):
        ax_r.axhline(y, color="k", lw=0.8, ls="--")
    ax_r.set_ylabel("(estimate - truth) / σ")
    ax.set_ylabel(ylabel)
    _verdict_title(ax, runs, col, ylabel.split(" [")[0])
    for a in (ax, ax_r):
        a.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax_r.set_xlabel("time [s]")
    fig.suptitle(f"{ylabel.split(' [')[0]}: estimate, truth, ±3σ; scenario: {scenario_title(runs)}")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def make_report(run_dirs: list[Path], out_dir: Path, workers: int = 1) -> list[Path]:
    """Write the figures for the runs in ``run_dirs`` (overlaid) into ``out_dir``, drawn
    in up to ``workers`` local processes (a figure is most of a second of matplotlib's
    layout and drawing); returns the PNG paths written:

    - ``misalignment_error.png``: E, N, U |error| and 3 sigma, whole run, log scale.
    - ``misalignment_error_steady.png``: the signed error scaled to the second half
      (the paper's Fig. 4/7).
    - ``installation_angles.png``: x, y, z estimates with truth (Fig. 8), each with its
      verdict (inside / outside 3 sigma, not estimated, unobserved).
    - ``sensor_errors.png``: the aiding sensor's scale factor, gyro drift, accel bias.
    - ``rejected_updates.png``: gate rejections over time and by measurement.
    - ``states/<state>.png``: one figure per estimated state (estimate, truth, ±3 sigma
      and the error over sigma), e.g. ``states/installation_x.png``.
    """
    if not run_dirs:
        raise ValueError("make_report needs at least one run folder")
    runs = [load_run(Path(d)) for d in run_dirs]
    for r, lab in zip(runs, run_labels(runs), strict=False):
        r.label = lab
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    inst, sensor = state_rows(runs)
    jobs: list[tuple[Any, ...]] = [
        (_misalignment_figure, runs, out_dir / "misalignment_error.png", False),
        (_misalignment_figure, runs, out_dir / "misalignment_error_steady.png", True),
        (
            _estimate_figure,
            runs,
            out_dir / "installation_angles.png",
            inst,
            "Installation angle estimates (IMU b against vehicle m) and truth",
        ),
        (_estimate_figure, runs, out_dir / "sensor_errors.png", sensor, SENSOR_TITLE),
        (_rejected_figure, runs, out_dir / "rejected_updates.png"),
    ]
    for col, ylabel in inst + sensor:
        if not any(r.has(col) and state_status(r, col)["status"] == "estimated" for r in runs):
            continue
        key = state_key(col, runs[0].summary.get("aiding") if len(runs) == 1 else None)
        if col == "dk":
            key = f"{sensor_name(runs).replace(' ', '_')}_scale_factor"
        (out_dir / "states").mkdir(exist_ok=True)
        jobs.append((_state_figure, runs, col, ylabel, out_dir / "states" / f"{key}.png"))
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(min(workers, len(jobs))) as pool:
            written = list(pool.map(_draw, jobs))
    else:
        written = [_draw(job) for job in jobs]
    return [p for p in written if p is not None]


SENSOR_TITLE = "Sensor error estimates and truth"


def _draw(job: tuple[Any, ...]) -> Path | None:
    """One figure function on its arguments (a job of :func:`make_report`)."""
    figure, *args = job
    return figure(*args)  # type: ignore[no-any-return]
