"""The information limit of a drive beside the filter's own sigma on it.

    .venv/bin/python scripts/information_limit.py trajectory2 --run out/t2

``--run DIR``: a finished run of the scenario (its ``truth_physics.npz`` is the drive, its
``summary.json`` the filter's sigma); without it the scenario is driven once into
``--out``. Prints the 1-sigma limit at the end for the misalignment E/N/U and the
installation angles x/z (arcmin), the filter's sigma and their ratio.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from align.units import ARCMIN  # noqa: E402
from vehiclesim.analysis.information_limit import information_limit  # noqa: E402
from vehiclesim.pipeline import run_scenario  # noqa: E402
from vehiclesim.scenario import load_scenario, with_overrides  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--run", type=Path, help="a finished run folder of this scenario")
    p.add_argument("--out", type=Path, default=Path("out/information_limit"))
    p.add_argument("--duration", type=float, help="s (default: the scenario's)")
    p.add_argument("--seed", type=int)
    args = p.parse_args()
    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = with_overrides(sc, duration_s=args.duration)
    run = args.run
    if run is None:
        run_scenario(sc, seed=args.seed, out_dir=args.out, record=False)
        run = args.out
    limit = information_limit(sc, run / "truth_physics.npz")
    end = limit.at(float(limit.t[-1]))
    summary = json.loads((run / "summary.json").read_text())
    sig = summary["misalignment_sigma_arcmin"]
    inst = summary["installation_angle_arcmin"]["sigma"]
    rows = [
        ("phi " + a, end["phi"][i] / ARCMIN, sig[a]) for i, a in enumerate(("east", "north", "up"))
    ]
    rows += [("alpha " + a, end["alpha"][i] / ARCMIN, inst[a]) for i, a in ((0, "x"), (2, "z"))]
    print(f"{sc.name}: at t = {limit.t[-1]:.1f} s, 1 sigma [arcmin]")
    print(f"{'state':10s} {'limit':>9s} {'filter':>9s} {'ratio':>7s}")
    for name, lim, filt in rows:
        print(f"{name:10s} {lim:9.4f} {filt:9.4f} {filt / lim:7.3f}")


if __name__ == "__main__":
    main()
