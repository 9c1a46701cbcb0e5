"""The rear axle's turn slip in a run's truth against the constraint's slip model.

    python scripts/slip_curve.py RUN_DIR [RUN_DIR ...] [--friction 0.9] [--start 61]
        [--scenario NAME]

For each run folder (``truth.parquet`` or ``truth.csv`` of ``vehiclesim run``, or a
campaign's kept trial folder) it bins the samples by lateral acceleration ``a_lat =
omega_z V`` and prints the truth's slip per ``omega_z V^2`` (the rear axle's sideways
velocity over it: the constraint filter's ``nhc_expected_slip_gain`` is this at small
slip), as the median and the least-squares value per bin, beside the factor the
constraint's tyre model (the magic formula) puts on the small-slip gain at that share of
the road friction (:func:`align.constraint.tyre_slip_factor`); then the small-slip gain
of the linear and the magic-formula model (median and least squares of the turns below
5 m/s^2), per run and over all runs; the least-squares length of a yaw-acceleration term
(the rear force's share that turns the car, with the yaw acceleration from 10 Hz interval
means as the filter sees it) and the residual without and with it; with ``--scenario``, the
residual on a low-friction road (mu < 0.5 under the car, the terrain rebuilt from the
scenario and the folder's seed) and elsewhere. Samples in a slide (side slip over 5
deg), airborne or below 2 m/s, and the first ``--start`` seconds (61: the fine
alignment's start), are left out. The numbers behind
``docs/results/magic-formula-tyre-2026-12-17.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from align.aligner_config import AlignerConfig
from align.constraint import rear_slip_velocity, tyre_slip_factor
from align.logs import read_table, stream_path
from vehiclesim.scenario import load_scenario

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


def read_truth(run: Path) -> dict[str, np.ndarray]:
    """A run's truth log as columns, with ``speed`` (horizontal, m/s), ``omega_z`` (rad/s,
    smoothed) and ``lateral`` (the rear axle's sideways velocity, m/s, + outwards in a
    left turn) added."""
    cols = ("t", "lat", "lon", "h", "v_e", "v_n", "q_w", "q_x", "q_y", "q_z", "side_slip_deg")
    table = read_table(stream_path(run, "truth"), (*cols, "airborne"), optional=("airborne",))
    tr = dict(zip((*cols, "airborne"), table.T, strict=True))
    tr["speed"] = np.hypot(tr["v_e"], tr["v_n"])
    q = np.column_stack([tr[k] for k in ("q_w", "q_x", "q_y", "q_z")])
    tr["omega_z"] = yaw_rate(tr["t"], q)
    # the truth's side slip is + with the velocity left of the nose: outwards in a right turn
    tr["lateral"] = -tr["speed"] * np.sin(np.radians(tr["side_slip_deg"]))
    return tr


def kept(tr: dict[str, np.ndarray], start_s: float) -> np.ndarray:
    """Samples not in a slide, not airborne, fast enough, after ``start_s``."""
    m = (np.abs(tr["side_slip_deg"]) < MAX_SIDE_SLIP_DEG) & (tr["speed"] > MIN_SPEED)
    return m & (tr["t"] > start_s) & ~(tr["airborne"] > 0)  # NaN (not in the log): kept


def slip_samples(
    tr: dict[str, np.ndarray], start_s: float = START_S
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a_lat, omega_z V^2, the rear axle's sideways velocity) of the kept samples (m/s^2,
    m^2/s^3, m/s)."""
    m = kept(tr, start_s)
    v, wz = tr["speed"][m], tr["omega_z"][m]
    return wz * v, wz * v * v, tr["lateral"][m]


def model_residual(tr: dict[str, np.ndarray], gain: float, friction: float) -> np.ndarray:
    """The rear axle's sideways velocity less the constraint's expected slip, m/s."""
    wz, v = tr["omega_z"], tr["speed"]
    slip = [rear_slip_velocity(w, s, gain, friction) for w, s in zip(wz, v, strict=True)]
    return tr["lateral"] - np.array(slip)


def yaw_accel_length(tr: dict[str, np.ndarray], start_s: float, gain: float, friction: float):  # type: ignore[no-untyped-def]
    """The least-squares length l (m) of a transient term ``-gain f l omega_dot V`` in the
    slip, omega_dot as the filter would see it (10 Hz interval means of the yaw rate,
    differenced), over the kept turns; and the residual RMS without and with it (m/s)."""
    t = tr["t"]
    yaw = np.cumsum(np.concatenate([[0.0], np.diff(t) * tr["omega_z"][1:]]))
    tk = np.arange(max(start_s, t[0]), t[-1], 0.1)
    mean_rate = np.diff(np.interp(tk, t, yaw)) / 0.1  # over (t_k-1, t_k]
    wdot = np.interp(t, tk[2:], np.diff(mean_rate) / 0.1)
    a_lat = tr["omega_z"] * tr["speed"]
    m = kept(tr, start_s) & (np.abs(a_lat) >= BINS[0][0]) & (t > tk[2])
    factor = np.array([tyre_slip_factor(a, friction) for a in a_lat[m]])
    x = -gain * factor * wdot[m] * tr["speed"][m]
    res = model_residual({k: c[m] for k, c in tr.items()}, gain, friction)
    length = float(np.sum(res * x) / np.sum(x * x)) if x.any() else math.nan
    return length, float(np.std(res)), float(np.std(res - length * x)) if x.any() else math.nan


def residual_by_friction(  # type: ignore[no-untyped-def]
    tr: dict[str, np.ndarray], start_s: float, gain: float, friction: float, scenario, seed: int
):
    """Rows (label, samples, residual RMS m/s, share over 0.06 m/s) on a low-friction road
    (mu < 0.5 under the rear axle, the drive's terrain rebuilt from its scenario and seed)
    and elsewhere."""
    from vehiclesim.physics.car_step import vehicle_params
    from vehiclesim.physics.simulation import route_and_terrain
    from vehiclesim.physics.vehicle import VehicleParams
    from vehiclesim.truth.geodesy import local_xy

    _, terrain = route_and_terrain(scenario, seed, vehicle_params(scenario, VehicleParams()))
    o = scenario.origin
    origin = (math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m)
    idx = np.flatnonzero(kept(tr, start_s))
    xy = np.array([local_xy(tr["lat"][i], tr["lon"][i], tr["h"][i], origin)[:2] for i in idx])
    mu = terrain.friction(xy)
    res = model_residual({k: c[idx] for k, c in tr.items()}, gain, friction)
    rows = []
    for label, m in (("mu < 0.5", mu < 0.5), ("mu >= 0.5", mu >= 0.5)):
        if m.any():
            rows.append(
                (label, int(m.sum()), float(np.std(res[m])), float(np.mean(np.abs(res[m]) > 0.06)))
            )
    return rows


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
    ap.add_argument(
        "--scenario", help="the runs' scenario: split the residual by the road's friction"
    )
    args = ap.parse_args()
    gain = AlignerConfig().nhc_expected_slip_gain
    scenario = load_scenario(args.scenario) if args.scenario else None
    pooled = []
    for run in args.runs:
        tr = read_truth(run)
        samples = slip_samples(tr, args.start)
        pooled.append(samples)
        print(run)
        print("  |a_lat| [m/s^2]  samples  gain median  gain LS  tyre factor")
        for lo, hi, n, med, ls, f in slip_table(samples, args.friction):
            print(f"  {lo:4.1f}-{hi:4.1f}      {n:7d}  {med:11.5f}  {ls:7.5f}  {f:12.2f}")
        print("  " + _gain_line(samples, args.friction))
        length, rms0, rms1 = yaw_accel_length(tr, args.start, gain, args.friction)
        print(
            f"  yaw-acceleration length {length:.2f} m: residual RMS {rms0:.4f} -> {rms1:.4f} m/s"
        )
        if scenario is not None:
            seed = int(run.name.split("_")[-1]) if run.name.startswith("seed_") else 0
            for label, n, rms, share in residual_by_friction(
                tr, args.start, gain, args.friction, scenario, seed
            ):
                print(f"  {label}: {n} samples, residual RMS {rms:.4f} m/s, over 0.06: {share:.3f}")
    if len(pooled) > 1:
        every = tuple(np.concatenate(c) for c in zip(*pooled, strict=True))
        print("all runs: " + _gain_line(every, args.friction))


if __name__ == "__main__":
    main()
