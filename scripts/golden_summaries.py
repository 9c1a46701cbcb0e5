"""Summaries of a fixed set of short runs, to check that a refactor changes no result.

``python scripts/golden_summaries.py --write tests/data/golden_summaries.json`` stores
them; ``tests/test_golden.py`` runs the same cases and compares every number to 1e-9
relative. Cases: an analytic drive live (recording on), its log replayed without the
constraint, its saved truth replayed with another seed, PyBullet on the smoke route, and
the static coarse alignment on an analytic drive that starts at rest.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vehiclesim.pipeline import align_log, run_scenario
from vehiclesim.scenario import load_scenario, parse_scenario, with_overrides
from vehiclesim.truth import analytic as ft

VOLATILE = ("created_utc", "wall_time_s", "real_time_factor", "source")


def _smoke(duration_s: float, **kw: Any):  # type: ignore[no-untyped-def]
    return with_overrides(load_scenario("smoke"), duration_s=duration_s, **kw)


def _motion() -> ft.VehicleMotion:
    return ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(amp=0.2, freq_hz=0.05))


def _analytic_live(root: Path) -> dict[str, Any]:
    sc = _smoke(12.0)
    states = _motion().states(sc.duration_s, sc.physics.rate_hz)
    return run_scenario(sc, seed=5, out_dir=root / "live", chassis_source=states, record=True)


def _log_replay(root: Path) -> dict[str, Any]:
    return align_log(
        root / "live", root / "replay", overrides={"alignment.use_nhc": False}, record=False
    )


def _truth_replay(root: Path) -> dict[str, Any]:
    return run_scenario(
        _smoke(12.0),
        seed=6,
        out_dir=root / "truth-replay",
        record=False,
        truth_replay=root / "live" / "truth_physics.npz",
    )


def _pybullet(root: Path) -> dict[str, Any]:
    return run_scenario(_smoke(15.0), seed=2, out_dir=root / "pybullet", record=True)


def _static_coarse(root: Path) -> dict[str, Any]:
    data = _smoke(14.0).model_dump()
    data["speed_profile"] = [
        {"t_s": 0.0, "speed_mps": 0.0},
        {"t_s": 6.0, "speed_mps": 0.0},
        {"t_s": 14.0, "speed_mps": 8.0},
    ]
    data["alignment"]["coarse"] = "static"
    data["alignment"]["coarse_duration_s"] = 6.0
    sc = parse_scenario(data)
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0))

    def states():  # type: ignore[no-untyped-def]  # at rest for 6 s, then accelerating
        for s in motion.states(sc.duration_s, sc.physics.rate_hz):
            moved = motion.state(max(0.0, s.t - 6.0))
            yield type(s)(s.t, s.p_w, moved.v_w, moved.C_m_w, moved.omega_wm_m, moved.wheels)

    summary = run_scenario(
        sc, seed=3, out_dir=root / "static", chassis_source=states(), record=False
    )
    return summary


CASES: dict[str, Callable[[Path], dict[str, Any]]] = {
    "analytic_live": _analytic_live,
    "log_replay_no_nhc": _log_replay,
    "truth_replay_seed6": _truth_replay,
    "pybullet_smoke": _pybullet,
    "static_coarse": _static_coarse,
}


def stable(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without what differs between identical runs (clock, paths)."""
    return {k: v for k, v in summary.items() if k not in VOLATILE}


def run_all(root: Path) -> dict[str, dict[str, Any]]:
    return {name: stable(case(root)) for name, case in CASES.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", type=Path, help="store the summaries in this JSON file")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        result = run_all(Path(tmp))
    text = json.dumps(result, indent=1, sort_keys=True)
    if args.write:
        args.write.write_text(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
