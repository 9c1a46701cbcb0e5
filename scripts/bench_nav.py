"""Per-sample cost of the navigation core (SINS and DR), microseconds per IMU sample.

Usage: .venv/bin/python scripts/bench_nav.py [n_samples]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from align import earth
from align import rotations as R
from align.dead_reckoning import DeadReckoning, DRState
from align.messages import ImuSample
from align.strapdown import NavState, Strapdown, sins_update


def main(n: int = 50_000) -> None:
    rng = np.random.default_rng(0)
    lat, lon, h, dt = np.radians(45.0), 0.1, 100.0, 0.005
    C = R.C_b_n_from_euler(0.01, -0.02, 0.7)
    v = np.array([10.0, 5.0, 0.0])
    s0 = NavState(0.0, C, v, lat, lon, h)
    f_b = C.T @ np.array([0.0, 0.0, earth.gravity(lat, h)])
    dth = rng.normal(scale=1e-4, size=(n, 3))
    dv = f_b * dt + rng.normal(scale=1e-3, size=(n, 3))
    samples = [ImuSample((k + 1) * dt, dth[k], dv[k]) for k in range(n)]

    def bench(name: str, fn) -> None:
        t0 = time.perf_counter()
        fn()
        us = (time.perf_counter() - t0) / n * 1e6
        print(f"{name:44s} {us:7.2f} us/sample  ({1e6 / us:9.0f} samples/s)")

    def shell_propagate() -> None:
        nav = Strapdown(s0)
        for s in samples:
            nav.propagate(s.t, s.dtheta_b, s.dv_b)

    def shell_step() -> None:
        nav = Strapdown(s0)
        for s in samples:
            nav.step(s)

    def pure() -> None:
        s = s0
        z = np.zeros(3)
        pa, pu = z, z
        for x in samples:
            s = sins_update(s, x.dtheta_b, x.dv_b, pa, pu, dt)
            pa, pu = x.dtheta_b, x.dv_b

    def dr_step() -> None:
        dr = DeadReckoning(
            DRState(0.0, C, lat, lon, h),
            np.eye(3),
            np.array([0.0, 2.0, -0.3]),
            np.array([0.1, 1.35, 0.5]),
        )
        for x in samples:
            dr.propagate(x.t, x.dtheta_b, 11.0)

    bench("Strapdown.propagate (floats, no NavState)", shell_propagate)
    bench("Strapdown.step (builds a NavState)", shell_step)
    bench("sins_update (pure function, arrays)", pure)
    bench("DeadReckoning.propagate", dr_step)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 50_000)
