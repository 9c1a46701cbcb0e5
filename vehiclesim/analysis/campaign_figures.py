"""Campaign figures a person reads at a glance (PNG, matplotlib without a display).

- ``errors_<scenario>.png``: the final misalignment error of every trial, per variant,
  east, north and up side by side, each trial a dot over a box of the spread, with the
  mean filter sigma as a +/-3 sigma bar: a variant whose dots leave its bar is
  overconfident. Where one variant's errors exceed the smallest bar by more than
  :data:`SYMLOG_SPAN` (a filter without gating that diverged), the axis is symmetric
  log, linear within that bar, so the honest variants stay readable beside it.
- ``convergence_<scenario>.png``: the convergence envelope over seeds per variant: the
  median |error| and its 95 % band against time with the mean filter sigma, log scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vehiclesim.analysis.campaign_table import history_path  # noqa: E402

_AXES = ("east", "north", "up")
SYMLOG_SPAN = 30.0  # errors beyond this many of the smallest 3-sigma bar: symlog axis
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def symlog_threshold(bars: Sequence[float], largest: float) -> float | None:
    """The linear range of a symmetric log axis for final errors up to ``largest`` beside
    3-sigma bars ``bars`` (arcmin): the smallest bar when ``largest`` exceeds it more than
    :data:`SYMLOG_SPAN` times (a diverged variant would flatten every other one to a line
    at zero), else None (a linear axis)."""
    usable = [b for b in bars if math.isfinite(b) and b > 0.0]
    if usable and largest > SYMLOG_SPAN * min(usable):
        return min(usable)
    return None


def error_distribution(rows: Sequence[dict[str, Any]], scenario: str, path: Path) -> Path:
    rs = [r for r in rows if r["scenario"] == scenario and not r.get("failure")]
    variants = list(dict.fromkeys(r["variant"] for r in rs))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), constrained_layout=True)
    rng = np.random.default_rng(0)  # jitter only
    for ax, axis in zip(axes, _AXES, strict=True):
        bars, largest = [], 0.0
        for i, v in enumerate(variants):
            e = np.array([r[f"error_{axis}_arcmin"] for r in rs if r["variant"] == v])
            sig = float(np.mean([r[f"sigma_{axis}_arcmin"] for r in rs if r["variant"] == v]))
            ax.boxplot([e], positions=[i], widths=0.5, showfliers=False)
            ax.plot(i + rng.uniform(-0.15, 0.15, len(e)), e, "o", ms=3, color=_COLOURS[i % 6])
            ax.errorbar(i + 0.35, 0.0, yerr=3 * sig, fmt="none", ecolor="0.4", capsize=4, lw=1.5)
            bars.append(3 * sig)
            largest = max(largest, float(np.max(np.abs(e), initial=0.0)))
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.set_xticks(range(len(variants)), variants, rotation=20)
        ylabel = "misalignment error [arcmin]"
        linthresh = symlog_threshold(bars, largest)
        if linthresh is not None:
            # the linear band (the honest variants) gets room of its own beside the decades
            ax.set_yscale("symlog", linthresh=linthresh, linscale=3.0)
            ylabel += ", symmetric log"
        ax.set_title(f"{axis}: final error (bar: mean filter 3 sigma)", fontsize=10)
        ax.set_ylabel(ylabel)
    n = len({r["seed"] for r in rs})
    fig.suptitle(f"{scenario}: final misalignment error over {n} seeds, per variant")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def convergence_envelope(
    root: Path, rows: Sequence[dict[str, Any]], scenario: str, path: Path
) -> Path:
    rs = [r for r in rows if r["scenario"] == scenario and not r.get("failure")]
    variants = list(dict.fromkeys(r["variant"] for r in rs))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharex=True)
    # fixed margins: a constrained layout's passes over the log axes' tick labels took
    # 1.6 s of the 2 s the figure cost, at the end of every campaign
    fig.subplots_adjust(left=0.055, right=0.99, bottom=0.12, top=0.85, wspace=0.3)
    for i, v in enumerate(variants):
        hist = [
            np.load(history_path(root, scenario, v, int(r["seed"])))
            for r in rs
            if r["variant"] == v
        ]
        m = min(len(h["t"]) for h in hist)
        t = hist[0]["t"][:m]
        err = np.abs(np.stack([h["err"][:m] for h in hist]))
        sig = np.mean(np.stack([h["sigma"][:m] for h in hist]), axis=0)
        for k, ax in enumerate(axes):
            c = _COLOURS[i % 6]
            lo, med, hi = np.percentile(err[:, :, k], [2.5, 50, 97.5], axis=0)
            ax.fill_between(t, np.maximum(lo, 1e-4), hi, color=c, alpha=0.15, lw=0)
            ax.plot(t, np.maximum(med, 1e-4), color=c, lw=1.5, label=f"{v}: median |error|")
            ax.plot(t, sig[:, k], color=c, lw=1.0, ls="--", label=f"{v}: mean sigma")
    for k, ax in enumerate(axes):
        ax.set_yscale("log")
        ax.set_title(f"{_AXES[k]}: |error| (median, 95 % band) and sigma", fontsize=11)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("arcmin")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    n = len({r["seed"] for r in rs})
    fig.suptitle(f"{scenario}: convergence over {n} seeds")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def campaign_figures(root: Path, rows: Sequence[dict[str, Any]], workers: int = 1) -> list[Path]:
    """Both figures of every scenario in ``rows`` into ``root``, drawn in up to
    ``workers`` local processes (each figure is a second or more of matplotlib's layout,
    while the campaign's workers are idle: the end of a campaign is serial otherwise)."""
    from vehiclesim.analysis.executors import run_jobs

    jobs = []
    for scenario in dict.fromkeys(r["scenario"] for r in rows if not r.get("failure")):
        mine = [r for r in rows if r["scenario"] == scenario]
        jobs.append((error_distribution, mine, scenario, root / f"errors_{scenario}.png"))
        path = root / f"convergence_{scenario}.png"
        jobs.append((convergence_envelope, root, mine, scenario, path))
    for _ in run_jobs(_draw, jobs, workers=min(workers, len(jobs))):
        pass  # a figure that fails raises here
    return [job[-1] for job in jobs]


def _draw(figure: Callable[..., Path], *args: Any) -> Path:
    """One figure function on its arguments (a job for :func:`run_jobs`)."""
    return figure(*args)
