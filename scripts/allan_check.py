"""Measure the virtual IMU's noise against its scenario parameters through the FULL
per-sample path (analytic static truth -> TruthBuilder -> VirtualImu), and the radar
scale-factor correlation time. Prints numbers; takes a few minutes for an hour.

    PYTHONPATH=. .venv/bin/python scripts/allan_check.py [--seconds 3600] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from align.messages import ImuSample
from align.units import G0
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.scenario import parse_scenario
from vehiclesim.sensors import SensorSuite, VirtualRadar
from vehiclesim.truth import analytic as ft
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.truth_row import TruthRow


def overlapping_adev(rate: np.ndarray, dt: float, m: int) -> float:
    """Overlapping Allan deviation of a rate series sampled every dt at tau = m dt."""
    c = np.concatenate(([0.0], np.cumsum(rate) * dt))
    tau = m * dt
    d = c[2 * m :] - 2 * c[m:-m] + c[: -2 * m]
    return float(np.sqrt(np.mean(d**2) / (2 * tau**2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    sc = parse_scenario(
        {
            "name": "allan",
            "duration_s": 7200,
            "route": {"segments": [{"length_m": 100}]},
            "speed_profile": [{"t_s": 0, "speed_mps": 0}],
        }
    )
    tb = TruthBuilder(sc)
    suite = SensorSuite(sc, a.seed, ideal=False)
    g, f = [], []
    t0 = time.perf_counter()
    for s in ft.stationary(30.0, 1.0, -0.5).states(a.seconds, sc.physics.rate_hz):
        m = suite.imu.step(tb.step(s))
        if isinstance(m, ImuSample):
            g.append(m.dtheta_b)
            f.append(m.dv_b)
    el = time.perf_counter() - t0
    dt = 1.0 / sc.sensors.imu.rate_hz
    g, f = np.array(g) / dt, np.array(f) / dt
    cfg = sc.sensors.imu
    arw = cfg.gyro_arw_deg_per_sqrt_h * math.pi / 180 / 60
    vrw = cfg.accel_vrw_g_per_sqrt_hz * G0
    print(f"{len(g)} IMU samples in {el:.1f} s ({el / len(g) / 2 * 1e6:.1f} us per physics step)")
    print("tau_s  gyro_adev/ARW(x,y,z)           accel_adev/VRW(x,y,z)")
    for tau in (0.1, 1.0, 10.0, 60.0):
        m = round(tau / dt)
        rg = [overlapping_adev(g[:, i], dt, m) * math.sqrt(tau) / arw for i in range(3)]
        ra = [overlapping_adev(f[:, i], dt, m) * math.sqrt(tau) / vrw for i in range(3)]
        print(
            f"{tau:6.1f} "
            + " ".join(f"{x:.3f}" for x in rg)
            + "    "
            + " ".join(f"{x:.3f}" for x in ra)
        )
    e = suite.true_errors.imu
    print("gyro bias drawn deg/h:", np.round(np.degrees(e.gyro_bias_b) * 3600, 5))

    cfg_r = RadarConfig(rate_hz=1)
    radar = VirtualRadar(cfg_r, 1, np.random.default_rng(a.seed))
    s = ft.straight(10.0).state(0.0)
    for k in range(100000):
        radar.step(
            TruthRow(
                10.0 * k,
                0.6,
                1.9,
                0.0,
                s.v_w,
                s.C_m_w,
                s.omega_wm_m,
                0.6,
                1.9,
                0.0,
                s.v_w,
                s.C_m_w,
                s.wheels,
                0.0,
                False,
            )
        )
    _, dK = radar.dK_series()
    rho = np.sum(dK[1:] * dK[:-1]) / np.sum(dK[:-1] ** 2)
    print(
        f"radar dK: tau {-10.0 / math.log(rho):.1f} s (set {cfg_r.scale_factor_correlation_s}),"
        f" sigma {np.std(dK):.3g} (set {cfg_r.scale_factor_sigma})"
    )


if __name__ == "__main__":
    main()
