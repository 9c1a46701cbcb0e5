"""The information limit of each kept drive of a campaign, beside the filter's own sigma.

    .venv/bin/python scripts/campaign_limits.py out/consistency [--per-scenario 5]

A campaign run with ``--keep-logs`` keeps each live drive's ``truth_physics.npz`` (or,
with ``--drives``, names the kept drive it replayed); for the
first ``--per-scenario`` seeds of every scenario (all by default) this computes the
limit of that very drive (:func:`vehiclesim.analysis.information_limit.information_limit`:
the same filter model on the drive's truth with error-free sensors; cached in the trial
folder as ``information_limit.npz``, about 45 s of CPU a 600 s drive) and writes
``OUT/limits.csv``: scenario, seed, the limit's and the filter's 1-sigma misalignment at
the end (E N U, arcmin) and their ratio. Prints per scenario the median and range of
the ratio and how many drives have the up sigma within 25 % of their own limit.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from align.units import ARCMIN  # noqa: E402
from vehiclesim.analysis.information_limit import information_limit  # noqa: E402
from vehiclesim.scenario import load_scenario, with_overrides  # noqa: E402

AXES = ("east", "north", "up")
CACHE = "information_limit.npz"
WITHIN = 0.25  # the "sigma within 25 % of the limit"
REPLAY = "truth replay "  # summary.json's source of a replayed drive


def drive_truth(folder: Path) -> Path | None:
    """The physics truth of the drive a trial folder ran: its own, or the kept drive it
    replayed (``vehiclesim campaign --drives``); None when neither is there."""
    if (folder / "truth_physics.npz").exists():
        return folder / "truth_physics.npz"
    summary = json.loads((folder / "summary.json").read_text())
    source = str(summary.get("source", ""))
    if source.startswith(REPLAY):
        npz = Path(source[len(REPLAY) :])
        return npz if npz.exists() else None
    return None


def end_limit(folder: Path) -> np.ndarray:
    """The limit's misalignment sigma (3,) arcmin at the end of the drive in ``folder``."""
    cache = folder / CACHE
    if cache.exists():
        return np.load(cache)["phi_sigma_end_arcmin"]
    summary = json.loads((folder / "summary.json").read_text())
    sc = with_overrides(load_scenario(summary["scenario"]), duration_s=summary["sim_time_s"])
    npz = drive_truth(folder)
    assert npz is not None
    limit = information_limit(sc, npz)
    end = limit.phi_sigma[-1] / ARCMIN
    np.savez(cache, t=limit.t, phi_sigma_arcmin=limit.phi_sigma / ARCMIN, phi_sigma_end_arcmin=end)
    return end


def drives(
    out: Path, variant: str, per_scenario: int | None, scenarios: list[str] | None = None
) -> list[tuple[str, int, Path]]:
    """(scenario, seed, folder) of the kept drives with a physics truth, seed-major."""
    found = []
    for scenario_dir in sorted((out / "trials").iterdir()):
        if scenarios and scenario_dir.name not in scenarios:
            continue
        folders = sorted((scenario_dir / variant).glob("seed_*"))
        folders = [f for f in folders if (f / "summary.json").exists() and drive_truth(f)]
        for f in folders[:per_scenario]:
            found.append((scenario_dir.name, int(f.name.split("_")[1]), f))
    return sorted(found, key=lambda d: (d[1], d[0]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="the campaign's --out folder (run with --keep-logs)")
    p.add_argument("--variant", default="full", help="the live variant whose drives to use")
    p.add_argument("--per-scenario", type=int, help="first N seeds of each scenario (all)")
    p.add_argument("--scenarios", nargs="+", metavar="NAME", help="only these (all)")
    p.add_argument("--csv", default="limits.csv", help="file name in OUT (limits.csv)")
    args = p.parse_args()
    rows = []
    for scenario, seed, folder in drives(args.out, args.variant, args.per_scenario, args.scenarios):
        limit = end_limit(folder)
        summary = json.loads((folder / "summary.json").read_text())
        sigma = np.array([summary["misalignment_sigma_arcmin"][a] for a in AXES])
        rows.append((scenario, seed, limit, sigma))
        print(
            f"{scenario} seed {seed}: limit {' / '.join(f'{x:.3f}' for x in limit)}', "
            f"filter/limit {' / '.join(f'{x:.3f}' for x in sigma / limit)}",
            flush=True,
        )
    with open(args.out / args.csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["scenario", "seed"]
            + [f"limit_{a}_arcmin" for a in AXES]
            + [f"sigma_{a}_arcmin" for a in AXES]
            + [f"ratio_{a}" for a in AXES]
        )
        for scenario, seed, limit, sigma in rows:
            w.writerow([scenario, seed, *limit, *sigma, *(sigma / limit)])
    for scenario in sorted({r[0] for r in rows}):
        ratio = np.array([r[3] / r[2] for r in rows if r[0] == scenario])
        up_ok = int(np.sum(np.abs(ratio[:, 2] - 1.0) <= WITHIN))
        med = " / ".join(f"{x:.3f}" for x in np.median(ratio, axis=0))
        lo = " / ".join(f"{x:.3f}" for x in ratio.min(axis=0))
        hi = " / ".join(f"{x:.3f}" for x in ratio.max(axis=0))
        print(
            f"{scenario} ({len(ratio)} drives): filter/limit E/N/U median {med}, "
            f"min {lo}, max {hi}; up within {WITHIN:.0%}: {up_ok}/{len(ratio)}"
        )


if __name__ == "__main__":
    main()
