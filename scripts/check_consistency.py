"""Error-free sensors through the project's own SINS and DR (DESIGN.md section 3).

    .venv/bin/python scripts/check_consistency.py trajectory2 [--duration S] [--truth NPZ]

Drives the scenario in PyBullet (or replays a saved truth_physics.npz), feeds the
error-free IMU and radar to a SINS and a DR started from the true state, and prints the
largest deviations from the truth (targets: SINS 10", 0.02 m/s, 1 m; DR attitude 10").
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vehiclesim.analysis.consistency import navigation_consistency
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.truth_log import truth_log_from_npz, truth_rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("scenario")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--truth", type=Path, default=None, help="a saved truth_physics.npz")
    args = p.parse_args()
    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = with_overrides(sc, duration_s=args.duration)
    t0 = time.perf_counter()
    if args.truth is not None:
        rows = (r for r in truth_rows(truth_log_from_npz(args.truth)) if r.t <= sc.duration_s)
    else:
        from vehiclesim.physics.simulation import PhysicsSim

        sim = PhysicsSim(sc, sc.seed)
        builder = TruthBuilder(sc)
        first = sim.settle()
        n = round(sc.duration_s * sc.physics.rate_hz)

        def drive():
            yield builder.step(first)
            for _ in range(n):
                yield builder.step(sim.step())

        rows = drive()
    result = navigation_consistency(sc, rows)
    print(f"{sc.name}: {result}  [{time.perf_counter() - t0:.0f} s wall]")
    ok = (
        result.sins_attitude_arcsec < 10
        and result.sins_velocity_mps < 0.02
        and result.sins_position_m < 1
        and result.dr_attitude_arcsec < 10
    )
    print("within targets" if ok else "OUTSIDE targets")


if __name__ == "__main__":
    main()
