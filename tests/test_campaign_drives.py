"""Campaign trials are physically different drives: each seed drives its own car, and
the filter-only variants of a seed run on that drive's own sensor log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vehiclesim.analysis.campaign import run_campaign
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides


def _truth(folder: Path) -> dict[str, np.ndarray]:
    table = np.genfromtxt(folder / "truth.csv", delimiter=",", names=True)
    return {k: table[k] for k in ("t", "v_u", "q_x")}


@pytest.mark.slow
def test_two_seeds_drive_two_different_cars_and_a_shared_drive_one(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    run_campaign(sc, seeds=[0, 1], root=tmp_path / "own", workers=1)
    a, b = (_truth(tmp_path / "own" / "smoke" / "full" / f"seed_{s:03d}") for s in (0, 1))
    assert np.array_equal(a["t"], b["t"])
    # the seed draws the road roughness: the body's bounce and pitch differ
    assert np.max(np.abs(a["v_u"] - b["v_u"])) > 1e-3
    assert np.max(np.abs(a["q_x"] - b["q_x"])) > 1e-5
    shared = run_campaign(sc, seeds=[0, 1], root=tmp_path / "shared", workers=1, shared_drive=True)
    assert (tmp_path / "shared" / "smoke" / "physics" / "truth_physics.npz").exists()
    assert [p.name for p in shared["full"]] == ["seed_000", "seed_001"]
    c, d = (_truth(tmp_path / "shared" / "smoke" / "full" / f"seed_{s:03d}") for s in (0, 1))
    np.testing.assert_array_equal(c["v_u"], d["v_u"])


@pytest.mark.slow
def test_a_filter_only_variant_on_the_log_equals_its_own_live_drive(tmp_path: Path) -> None:
    """no-nhc run on the full trial's log gives the numbers of a live drive of no-nhc
    with the same seed (same samples, same filter); a second call reruns nothing."""
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    folders = run_campaign(
        sc, seeds=[3], root=tmp_path / "c", variants=["full", "no-nhc"], workers=1
    )
    on_log = folders["no-nhc"][0]
    live = run_scenario(
        with_overrides(sc, **{"alignment.use_nhc": False}),
        seed=3,
        out_dir=tmp_path / "live",
        record=False,
        save_physics_truth=False,
    )
    logged = json.loads((on_log / "summary.json").read_text())
    for key in ("misalignment_error_arcmin", "misalignment_sigma_arcmin"):
        for axis, value in live[key].items():
            assert logged[key][axis] == pytest.approx(value, rel=1e-9, abs=1e-12), (key, axis)
    stamp = (on_log / "summary.json").stat().st_mtime_ns
    run_campaign(sc, seeds=[3], root=tmp_path / "c", variants=["full", "no-nhc"], workers=1)
    assert (on_log / "summary.json").stat().st_mtime_ns == stamp
