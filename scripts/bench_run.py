"""Benchmark of whole runs: live pipeline with and without the recording, and replay.

    .venv/bin/python scripts/bench_run.py [SCENARIO] [--duration S] [--out DIR]

Prints wall time and real-time factor of (1) the live pipeline (physics, truth,
sensors, aligner, logs) with the Rerun recording, (2) the same without it, their ratio
(the logging overhead), the output file sizes, and (3) a replay of the saved truth
through fresh sensors and the aligner (what Monte Carlo trials cost). Targets from the
brief: live 30x real time, replay 200x.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides


def _timed(label: str, sim_s: float, fn) -> float:
    t0 = time.perf_counter()
    fn()
    wall = time.perf_counter() - t0
    print(f"{label:34s} {wall:8.1f} s wall  {sim_s / wall:7.1f}x real time", flush=True)
    return wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("scenario", nargs="?", default="trajectory2")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--out", type=Path, default=Path("out/bench_run"))
    args = p.parse_args()
    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = with_overrides(sc, duration_s=args.duration)
    d = sc.duration_s
    print(f"{sc.name}, {d:.0f} s simulated, load average {os.getloadavg()[0]:.2f}")
    on = _timed(
        "live, recording on", d, lambda: run_scenario(sc, out_dir=args.out / "on", record=True)
    )
    off = _timed(
        "live, recording off", d, lambda: run_scenario(sc, out_dir=args.out / "off", record=False)
    )
    print(f"recording overhead: on/off wall-time ratio {on / off:.3f}")
    for f in sorted((args.out / "on").iterdir()):
        if f.is_file():
            print(f"  {f.name:22s} {f.stat().st_size / 1e6:9.2f} MB")
    _timed(
        "replay of the saved truth",
        d,
        lambda: run_scenario(
            sc,
            seed=sc.seed + 1,
            out_dir=args.out / "replay",
            record=False,
            truth_replay=args.out / "off" / "truth_physics.npz",
        ),
    )


if __name__ == "__main__":
    main()
