"""Campaign trials are physically different drives: each seed drives its own car."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vehiclesim.analysis.campaign import run_campaign
from vehiclesim.scenario import load_scenario, with_overrides


def _truth(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "truth_physics.npz") as z:
        return {k: z[k] for k in ("t", "v_u", "omega_x", "lat")}


@pytest.mark.slow
def test_two_seeds_drive_two_different_cars_and_a_shared_drive_one(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    run_campaign(sc, seeds=[0, 1], root=tmp_path / "own", workers=1)
    a, b = (_truth(tmp_path / "own" / "smoke" / "drives" / f"seed_{s:03d}") for s in (0, 1))
    assert np.array_equal(a["t"], b["t"])
    # the seed draws the road roughness: the body's bounce and pitch rate differ
    assert np.max(np.abs(a["v_u"] - b["v_u"])) > 1e-3
    assert np.max(np.abs(a["omega_x"] - b["omega_x"])) > 1e-3
    shared = run_campaign(sc, seeds=[0, 1], root=tmp_path / "shared", workers=1, shared_drive=True)
    assert not (tmp_path / "shared" / "smoke" / "drives").exists()
    assert (tmp_path / "shared" / "smoke" / "physics" / "truth_physics.npz").exists()
    assert [p.name for p in shared["full"]] == ["seed_000", "seed_001"]
