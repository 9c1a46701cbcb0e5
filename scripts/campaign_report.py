"""Markdown tables of a campaign folder, one per scenario, one row per variant.

    python scripts/campaign_report.py CAMPAIGN_DIR [--variants full odometer ...]

Reads the folder's ``trials.parquet`` and histories (written by ``vehiclesim campaign``;
a campaign still running or interrupted gives the trials it has finished) and prints,
per variant: trials; RMS and largest |error| of the final misalignment (E / N / U,
arcmin); the mean sigma of up; the mean NEES against its 95 % band; the share of trials
whose final error is inside 3 sigma on every axis and the share of (seed, time) samples
inside 3 sigma (E / N / U, from the histories); mean rejected velocity and constraint
updates, slides and lock-outs per trial. The numbers a closing note quotes, from files a
reader can open.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
from vehiclesim.analysis.campaign_table import statistics  # noqa: E402

AXES = ("east", "north", "up")


def end_inside_fraction(trials: pd.DataFrame) -> float:
    """Share of trials whose final error is within 3 sigma on all three axes."""
    inside = pd.Series(True, index=trials.index)
    for a in AXES:
        inside &= trials[f"error_{a}_arcmin"].abs() <= 3.0 * trials[f"sigma_{a}_arcmin"]
    return float(inside.mean())


def _g(x: float) -> str:
    return f"{x:.3g}" if abs(x) >= 1000 or abs(x) < 0.01 else f"{x:.2f}"


def scenario_table(
    scenario: str, stats: dict[str, Any], trials: pd.DataFrame, variants: list[str]
) -> str:
    head = (
        "| variant | trials | RMS E / N / U ['] | max abs E / N / U ['] | mean sigma U ['] "
        "| NEES (mean; 95 % band) | inside 3 sigma at the end | inside 3 sigma over time "
        "E / N / U | rejected velocity / constraint | slides, lock-outs |"
    )
    lines = [f"### {scenario}", "", head, "|" + "---|" * 10]
    for v in variants:
        s = stats.get(v)
        if not s or "trials" not in s:
            continue
        rows = trials[(trials.scenario == scenario) & (trials.variant == v)]
        rms = " / ".join(_g(s[a]["error_rms_arcmin"]) for a in AXES)
        mx = " / ".join(_g(s[a]["error_max_abs_arcmin"]) for a in AXES)
        lo, hi = s["nees_band_95"]
        over_time = " / ".join(f"{s['inside_3sigma_fraction'][a]:.3f}" for a in AXES)
        rej = s["rejected_mean"]
        lines.append(
            f"| {v} | {s['trials']} | {rms} | {mx} | {_g(s['up']['sigma_mean_arcmin'])} "
            f"| {_g(s['nees_mean'])} ({lo:.2f}-{hi:.2f}) | {end_inside_fraction(rows):.2f} "
            f"| {over_time} | {rej['velocity']:.1f} / {rej['nhc']:.1f} "
            f"| {s.get('slides_mean', 0.0):.1f}, {s.get('constraint_lockouts_mean', 0.0):.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("campaign", type=Path)
    ap.add_argument("--variants", nargs="+", default=None, help="rows, in this order")
    args = ap.parse_args()
    table = pq.read_table(args.campaign / "trials.parquet")
    stats = statistics(table.to_pylist(), args.campaign)
    trials = table.to_pandas()
    trials = trials[trials.failure.isna() | (trials.failure == "")]
    for scenario in sorted(stats):
        variants = args.variants or sorted(stats[scenario])
        print(scenario_table(scenario, stats[scenario], trials, variants))
        print()


if __name__ == "__main__":
    main()
