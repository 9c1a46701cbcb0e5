"""The rear axle's turn slip in a run's truth against the constraint's slip model.

    python scripts/slip_curve.py RUN_DIR [RUN_DIR ...] [--friction 0.9] [--start 61]

For each run folder (``truth.parquet`` or ``truth.csv`` of ``vehiclesim run``, or a
campaign's kept trial folder) it bins the samples by lateral acceleration ``a_lat =
omega_z V`` and prints the truth's slip per ``omega_z V^2`` (the rear axle's sideways
velocity over it: the constraint filter's ``nhc_expected_slip_gain`` is this at small
slip), as the median and the least-squares value per bin, beside the factor the
constraint's tyre model (the magic formula) puts on the small-slip gain at that share of
the road friction (:func:`align.constraint.tyre_slip_factor`); then the small-slip gain
of the linear and the magic-formula model (median and least squares of the turns below
5 m/s^2), per run and over all runs. Samples in a slide (side slip over 5 deg), airborne
or below 2 m/s, and the first ``--start`` seconds (61: the fine alignment's start), are
left out. The numbers behind
``docs/results/nervous-driver-2026-12-17.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from align.constraint import tyre_slip_factor
from align.logs import read_table, stream_path

BINS = ((0.3, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 5.0), (5.0, 7.0), (7.0, 10.0))
MAX_SIDE_SLIP_DEG = 5.0
MIN_SPEED = 2.0
START_S = 61.0
FIT_MAX_MPS2 = 5.0
SMOOTH_S = 0.05  # the yaw rate's moving mean: differentiated attitude is noisy


def yaw_rate(t: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """omega_z (rad/s) of the body's forward axis y in ENU, from scalar-first
    quaternions (n, 4), smoothed over SMOOTH_S."""
    w, x, y, z = q_wxyz.T
    yaw = np.unwrap(np.arctan2(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)))
    rate = -np.gradient(yaw, t)  # heading of y from north is clockwise; omega_z is not
    n = max(1, round(SMOOTH_S / float(np.median(np.diff(t)))))
    return np.convolve(rate, np.ones(n) / n, mode="same")


def slip_samples(run: Path, start_s: float = START_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a_lat, omega_z V^2, the rear axle's sideways velocity) of a run's kept truth
    samples (m/s^2, m^2/s^3, m/s)."""
    cols = ("t", "v_e", "v_n", "q_w", "q_x", "q_y", "q_z", "side_slip_deg", "airborne")
    table = read_table(stream_path(run, "truth"), cols, optional=("airborne",))
    tr = dict(zip(cols, table.T, strict=True))
    t = tr["t"]
    v = np.hypot(tr["v_e"], tr["v_n"])
    q = np.column_stack([tr[k] for k in ("q_w", "q_x", "q_y", "q_z")])
    beta = np.radians(tr["side_slip_deg"])
    wz = yaw_rate(t, q)
    lateral = v * np.sin(beta)  # the rear axle's sideways velocity (truth's convention)
    keep = (np.abs(np.degrees(beta)) < MAX_SIDE_SLIP_DEG) & (v > MIN_SPEED) & (t > start_s)
    keep &= ~(tr["airborne"] > 0)  # NaN (not in the log): kept
    return (wz * v)[keep], (wz * v * v)[keep], lateral[keep]


def slip_table(
    samples: tuple[np.ndarray, np.ndarray, np.ndarray], friction: float
) -> list[tuple[float, float, int, float, float, float]]:
    """Rows (a_lo, a_hi, samples, median gain, least-squares gain, tyre factor)."""
    a_lat, x, lateral = samples
    rows = []
    for lo, hi in BINS:
        m = (np.abs(a_lat) >= lo) & (np.abs(a_lat) < hi)
        if m.sum() < 20:
            continue
        gain = np.abs(lateral[m] / x[m])
        ls = abs(float(np.sum(lateral[m] * x[m]) / np.sum(x[m] ** 2)))
        factor = tyre_slip_factor(0.5 * (lo + hi), friction)
        rows.append((lo, hi, int(m.sum()), float(np.median(gain)), ls, factor))
    return rows


def small_slip_gain(
    samples: tuple[np.ndarray, np.ndarray, np.ndarray], friction: float
) -> tuple[float, float]:
    """The small-slip gain of the model ``gain omega_z V^2 f(a_lat)`` (f the tyre factor
    at ``friction``, 1 for the linear tyre at 0) over the turns with |a_lat| from the
    first bin's lower edge to FIT_MAX_MPS2: (median, least squares). Above it the slide
    cut at 5 deg truncates the spread."""
    a_lat, x, lateral = samples
    m = (np.abs(a_lat) >= BINS[0][0]) & (np.abs(a_lat) < FIT_MAX_MPS2)
    if not m.any():
        return math.nan, math.nan
    model = x[m] * np.array([tyre_slip_factor(a, friction) for a in a_lat[m]])
    ls = abs(float(np.sum(lateral[m] * model) / np.sum(model**2)))
    return float(np.median(np.abs(lateral[m] / model))), ls


def _gain_line(samples: tuple[np.ndarray, np.ndarray, np.ndarray], friction: float) -> str:
    (lin_med, lin_ls), (mf_med, mf_ls) = (
        small_slip_gain(samples, 0.0),
        small_slip_gain(samples, friction),
    )
    return (
        f"small-slip gain (median, LS): linear tyre {lin_med:.5f} {lin_ls:.5f}, "
        f"magic formula {mf_med:.5f} {mf_ls:.5f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--friction", type=float, default=0.9, help="road friction of the model")
    ap.add_argument("--start", type=float, default=START_S, help="s left out at the start")
    args = ap.parse_args()
    pooled = []
    for run in args.runs:
        samples = slip_samples(run, args.start)
        pooled.append(samples)
        print(run)
        print("  |a_lat| [m/s^2]  samples  gain median  gain LS  tyre factor")
        for lo, hi, n, med, ls, f in slip_table(samples, args.friction):
            print(f"  {lo:4.1f}-{hi:4.1f}      {n:7d}  {med:11.5f}  {ls:7.5f}  {f:12.2f}")
        print("  " + _gain_line(samples, args.friction))
    if len(pooled) > 1:
        every = tuple(np.concatenate(c) for c in zip(*pooled, strict=True))
        print("all runs: " + _gain_line(every, args.friction))


if __name__ == "__main__":
    main()
