"""Cost of recording a synthetic 600 s run with vehiclesim.output.recording.Recorder.

Logs what the runner logs: ~30 scalar series at the filter rate, the car pose and three
path points at the pose rate, a few events. Prints wall time, rows/s, us per call and
the file size. Usage: .venv/bin/python scripts/bench_recording.py [--rate-hz 100]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
from vehiclesim.output import blueprint as B
from vehiclesim.output import paths as P
from vehiclesim.output import recording as R


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=600.0, help="simulated s")
    ap.add_argument("--rate-hz", type=float, default=100.0, help="scalar and pose rate")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    entities = list(B.SERIES)[:30]
    n = int(args.duration * args.rate_hz)
    dt = 1.0 / args.rate_hz
    values = rng.normal(size=(n, len(entities)))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.rrd"
        t0 = time.perf_counter()
        t_scalars = t_pose = 0.0
        with R.Recorder(path, "bench") as rec:
            rec.log_car_box(np.array([0.9, 2.3, 0.7]))
            for k in range(n):
                t = k * dt
                a = time.perf_counter()
                rec.log_scalars(t, dict(zip(entities, values[k], strict=False)))
                b = time.perf_counter()
                p = np.array([0.0, 15.0 * t, 0.0])
                rec.log_pose(t, p, q)
                for name in P.PATH_NAMES:
                    rec.log_path_point(t, name, p)
                t_scalars += b - a
                t_pose += time.perf_counter() - b
                if k % int(30 * args.rate_hz) == 0:
                    rec.log_event(t, f"synthetic event at {t:.0f} s", "INFO")
        wall = time.perf_counter() - t0
        size = path.stat().st_size
    rows = n * (len(entities) + 1)
    print(
        f"simulated {args.duration:.0f} s at {args.rate_hz:.0f} Hz: {n} steps, "
        f"{len(entities)} scalar series + pose + {len(P.PATH_NAMES)} paths"
    )
    print(f"wall time           {wall:8.2f} s  ({args.duration / wall:.0f}x real time)")
    print(f"rows logged         {rows:8d}  ({rows / wall:,.0f} rows/s)")
    print(f"log_scalars (30)    {t_scalars / n * 1e6:8.1f} us per call (incl. periodic sends)")
    print(f"log_pose + 3 paths  {t_pose / n * 1e6:8.1f} us per step")
    print(f"file size           {size / 1e6:8.2f} MB")


if __name__ == "__main__":
    main()
