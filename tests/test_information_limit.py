"""The information limit of a drive (an ideal filter linearised at the drive's truth)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from align.units import ARCMIN
from vehiclesim.analysis.information_limit import information_limit
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft

DURATION_S = 40.0


def _drive(tmp: Path, name: str, motion: ft.VehicleMotion) -> tuple[Path, dict]:
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    out = tmp / name
    summary = run_scenario(
        sc,
        seed=4,
        out_dir=out,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    return out, summary


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict]]:
    tmp = tmp_path_factory.mktemp("limit")
    return {
        "straight": _drive(tmp, "straight", ft.VehicleMotion(forward=ft.Profile(c0=10.0))),
        "weaving": _drive(
            tmp,
            "weaving",
            ft.VehicleMotion(forward=ft.Profile(c0=10.0), yaw=ft.Profile(amp=0.5, freq_hz=0.05)),
        ),
    }


def test_the_limit_never_exceeds_the_prior_and_only_falls(drives: dict) -> None:
    """Information accumulates: between updates that say little (a weaving drive between
    its turns) the process noise may lift sigma, by at most 1.3e-4 of itself on these
    drives, never by 0.1 % above its lowest so far."""
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    for folder, _ in drives.values():
        limit = information_limit(sc, folder / "truth_physics.npz")
        lowest = np.minimum.accumulate(limit.phi_sigma, axis=0)
        assert np.all(limit.phi_sigma <= lowest * (1 + 1e-3))
        prior = np.radians(np.array(sc.alignment.initial_attitude_error_deg))
        assert np.all(limit.phi_sigma[0] <= prior * (1 + 1e-9))


def test_the_filter_sigma_sits_at_the_limit_of_its_own_drive(drives: dict) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    folder, summary = drives["weaving"]
    limit = information_limit(sc, folder / "truth_physics.npz")
    assert limit.t[-1] == pytest.approx(DURATION_S, abs=0.2)
    sigma = np.array([summary["misalignment_sigma_arcmin"][a] for a in ("east", "north", "up")])
    ratio = sigma / (limit.phi_sigma[-1] / ARCMIN)
    # the same filter model linearised at its estimate instead of the truth: within 25 %
    assert np.all(np.abs(ratio - 1.0) < 0.25), ratio
