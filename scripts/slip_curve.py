"""The rear axle's turn slip in a run's truth against the constraint's slip model.

    python scripts/slip_curve.py RUN_DIR [RUN_DIR ...] [--friction 0.9]

For each run folder (``truth.parquet`` or ``truth.csv`` of ``vehiclesim run``, or a
campaign's kept trial folder) it bins the samples by lateral acceleration ``a_lat =
omega_z V`` and prints the truth's slip per ``omega_z V^2`` (the rear axle's sideways
velocity over it: the constraint filter's ``nhc_expected_slip_gain`` is this at small
slip), as the median and the least-squares value per bin, beside the factor the brush
tyre model puts on the small-slip gain at that share of the road friction
(:func:`align.constraint.tyre_slip_factor`). Samples in a slide (side slip over 5 deg),
airborne or below 2 m/s, and the first 61 s, are left out. The numbers behind
``docs/results/nervous-driver-2026-12-17.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from align.constraint import tyre_slip_factor
from align.logs import read_table, stream_path

BINS = ((0.3, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 5.0), (5.0, 7.0), (7.0, 10.0))
MAX_SIDE_SLIP_DEG = 5.0
MIN_SPEED = 2.0
START_S = 61.0
SMOOTH_S = 0.05  # the yaw rate's moving mean: differentiated attitude is noisy


def yaw_rate(t: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """omega_z (rad/s) of the body's forward axis y in ENU, from scalar-first
    quaternions (n, 4), smoothed over SMOOTH_S."""
    w, x, y, z = q_wxyz.T
    yaw = np.unwrap(np.arctan2(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)))
    rate = -np.gradient(yaw, t)  # heading of y from north is clockwise; omega_z is not
    n = max(1, round(SMOOTH_S / float(np.median(np.diff(t)))))
    return np.convolve(rate, np.ones(n) / n, mode="same")


def slip_table(run: Path, friction: float) -> list[tuple[float, float, int, float, float, float]]:
    """Rows (a_lo, a_hi, samples, median gain, least-squares gain, brush factor)."""
    cols = ("t", "v_e", "v_n", "q_w", "q_x", "q_y", "q_z", "side_slip_deg", "airborne")
    table = read_table(stream_path(run, "truth"), cols, optional=("airborne",))
    tr = dict(zip(cols, table.T, strict=True))
    t = tr["t"]
    v = np.hypot(tr["v_e"], tr["v_n"])
    q = np.column_stack([tr[k] for k in ("q_w", "q_x", "q_y", "q_z")])
    beta = np.radians(tr["side_slip_deg"])
    wz = yaw_rate(t, q)
    lateral = v * np.sin(beta)  # the rear axle's sideways velocity (truth's convention)
    keep = (np.abs(np.degrees(beta)) < MAX_SIDE_SLIP_DEG) & (v > MIN_SPEED) & (t > START_S)
    keep &= ~(tr["airborne"] > 0)  # NaN (not in the log): kept
    x = wz * v * v
    rows = []
    for lo, hi in BINS:
        m = keep & (np.abs(wz * v) >= lo) & (np.abs(wz * v) < hi)
        if m.sum() < 20:
            continue
        gain = np.abs(lateral[m] / x[m])
        ls = abs(float(np.sum(lateral[m] * x[m]) / np.sum(x[m] ** 2)))
        brush = tyre_slip_factor(0.5 * (lo + hi), friction)
        rows.append((lo, hi, int(m.sum()), float(np.median(gain)), ls, brush))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--friction", type=float, default=0.9, help="road friction of the model")
    args = ap.parse_args()
    for run in args.runs:
        print(run)
        print("  |a_lat| [m/s^2]  samples  gain median  gain LS  brush factor")
        for lo, hi, n, med, ls, f in slip_table(run, args.friction):
            print(f"  {lo:4.1f}-{hi:4.1f}      {n:7d}  {med:11.5f}  {ls:7.5f}  {f:12.2f}")


if __name__ == "__main__":
    main()
