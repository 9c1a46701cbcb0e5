"""A long drive through the whole pipeline: numerically healthy and flat in memory?

Drives an analytic weaving, climbing drive (fake truth, no PyBullet: the point is the
navigation and the filter over a long time) for ``--duration`` seconds (default one hour)
with the default sensors and filter, and prints: wall time and real-time factor, the
process's resident memory at 10 % of the run and at the end (the growth between them),
and the covariance's health over the whole run (largest asymmetry and smallest
eigenvalue of the correlation matrix, checked at every filter update).

    .venv/bin/python scripts/hour_drive.py --duration 3600 --out out/hour
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from vehiclesim.pipeline import run_scenario  # noqa: E402
from vehiclesim.scenario import load_scenario, with_overrides  # noqa: E402
from vehiclesim.truth import analytic as ft  # noqa: E402


def rss_mb() -> float:
    """Resident set size now, MB (Linux /proc; the peak from getrusage elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3600.0, help="s of driving")
    p.add_argument("--out", type=Path, default=Path("out/hour"))
    p.add_argument("--record", action="store_true", help="also write recording.rrd")
    args = p.parse_args()
    sc = with_overrides(load_scenario("smoke"), duration_s=args.duration)
    motion = ft.VehicleMotion(
        forward=ft.Profile(c0=12.0, amp=2.0, freq_hz=1 / 300),
        yaw=ft.Profile(amp=0.6, freq_hz=1 / 120),
        pitch=ft.Profile(amp=0.03, freq_hz=1 / 90),
    )
    marks: dict[str, float] = {}

    def progress(t: float, duration: float, wall: float, err: object) -> None:
        if "early" not in marks and t >= 0.1 * duration:
            marks["early"] = rss_mb()

    t0 = time.perf_counter()
    summary = run_scenario(
        sc,
        seed=1,
        out_dir=args.out,
        record=args.record,
        progress=progress,
        save_physics_truth=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    wall = time.perf_counter() - t0
    end = rss_mb()
    health = summary["covariance_health"]
    print(
        json.dumps(
            {
                "duration_s": args.duration,
                "wall_s": round(wall, 1),
                "real_time_factor": round(args.duration / wall, 1),
                "rss_mb_at_10_percent": round(marks.get("early", float("nan")), 1),
                "rss_mb_at_end": round(end, 1),
                "rss_growth_mb": round(end - marks.get("early", float("nan")), 1),
                "covariance_max_asymmetry": health["max_asymmetry"],
                "covariance_min_correlation_eigenvalue": health["min_correlation_eigenvalue"],
                "status": summary["status"],
                "misalignment_error_arcmin": summary["misalignment_error_arcmin"],
                "misalignment_sigma_arcmin": summary["misalignment_sigma_arcmin"],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
