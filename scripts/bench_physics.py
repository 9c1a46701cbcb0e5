"""Wall time of the physics loop, split by phase.

Usage: .venv/bin/python scripts/bench_physics.py [SCENARIO] [SECONDS]
(default: trajectory2, 600 s). Prints microseconds per step for the wheels (the
compiled kernel: hardpoints, the four terrain ray casts, the tyre/suspension model,
drag), PyBullet (forces + stepSimulation), the state read and
conversion, and the driver, and the real-time factor. The first run on a machine also
compiles the numba kernels (cached in __pycache__ afterwards): that time is in "init".
"""

from __future__ import annotations

import sys
import time

from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.scenario import load_scenario


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "trajectory2"
    scenario = load_scenario(name)
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else min(600.0, scenario.duration_s)
    t0 = time.perf_counter()
    sim = PhysicsSim(scenario)
    t_init = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim.settle()
    t_settle = time.perf_counter() - t0
    n = round(seconds / sim.dt)
    sim.timing_enabled = True
    t0 = time.perf_counter()
    c0 = time.process_time()
    for _ in range(n):
        st = sim.step()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    us = {k: v / n * 1e6 for k, v in sim.timing.items()}
    total = wall / n * 1e6
    print(f"scenario {name}: {seconds:.0f} s of physics at {1 / sim.dt:.0f} Hz = {n} steps")
    print(
        f"init {t_init:.2f} s, settle {t_settle:.2f} s, run {wall:.2f} s wall, "
        f"{cpu:.2f} s CPU (real-time factor {seconds / wall:.1f}x wall, "
        f"{seconds / cpu:.1f}x CPU; CPU < wall means other processes shared the cores)"
    )
    for k in ("wheels", "step", "state", "driver"):
        print(f"  {k:8s} {us[k]:7.1f} us/step")
    rest = total - sum(us.values())
    print(f"  {'other':8s} {rest:7.1f} us/step   (total {total:.1f} us/step)")
    print(
        f"final t = {st.t:.1f} s, position {st.p_w.round(1)}, "
        f"slow-path ray casts {sim.terrain.ray_fallbacks}, "
        f"route s = {sim.driver.last.s_m:.0f} m, "
        f"lateral {sim.driver.last.lateral_m:+.3f} m"
    )
    sim.close()


if __name__ == "__main__":
    main()
