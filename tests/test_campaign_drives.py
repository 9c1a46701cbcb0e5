"""Campaign trials are physically different drives: each seed drives its own car, and
the filter-only variants of a seed (radar or odometer aiding among them) run on that one
drive; a shared drive (a sensor-only study) replays one drive through every seed's
sensors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from align.logs import TRUTH_COLUMNS, read_table, stream_path
from vehiclesim.analysis.campaign_command import run_campaign_command
from vehiclesim.analysis.trials import VARIANTS
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides


def _truth(folder: Path) -> dict[str, np.ndarray]:
    table = read_table(stream_path(folder, "truth"), TRUTH_COLUMNS)
    return {k: table[:, TRUTH_COLUMNS.index(k)] for k in ("t", "v_u", "q_x")}


def _trial(out: Path, variant: str, seed: int) -> Path:
    return out / "trials" / "smoke" / variant / f"seed_{seed:03d}"


@pytest.mark.slow
def test_two_seeds_drive_two_different_cars_and_a_shared_drive_one(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    own = tmp_path / "own"
    run_campaign_command([sc], [0, 1], ["full"], own, keep_logs=True, progress=None)
    a, b = (_truth(_trial(own, "full", s)) for s in (0, 1))
    assert np.array_equal(a["t"], b["t"])
    # the seed draws the road roughness: the body's bounce and pitch differ
    assert np.max(np.abs(a["v_u"] - b["v_u"])) > 1e-3
    assert np.max(np.abs(a["q_x"] - b["q_x"])) > 1e-5
    shared = tmp_path / "shared"
    stats = run_campaign_command(
        [sc], [0, 1], ["full"], shared, keep_logs=True, shared_drive=True, progress=None
    )
    assert (shared / "shared_drive" / "smoke" / "truth_physics.npz").exists()
    assert stats["smoke"]["full"]["trials"] == 2
    c, d = (_truth(_trial(shared, "full", s)) for s in (0, 1))
    np.testing.assert_array_equal(c["v_u"], d["v_u"])
    # ... through each seed's own sensor errors
    e0, e1 = (json.loads((_trial(shared, "full", s) / "summary.json").read_text()) for s in (0, 1))
    assert e0["misalignment_error_arcmin"] != e1["misalignment_error_arcmin"]


@pytest.mark.slow
def test_a_filter_only_variant_on_the_shared_drive_equals_its_own_drive(tmp_path: Path) -> None:
    """no-nhc beside full on one drive gives the numbers of a drive of no-nhc alone with
    the same seed (same samples, same filter); a second call reruns nothing."""
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    out = tmp_path / "c"
    run_campaign_command([sc], [3], ["full", "no-nhc"], out, keep_logs=True, progress=None)
    on_log = _trial(out, "no-nhc", 3)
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
    run_campaign_command([sc], [3], ["full", "no-nhc"], out, keep_logs=True, progress=None)
    assert (on_log / "summary.json").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_radar_and_odometer_aiding_share_one_drive_and_score_every_state(
    tmp_path: Path,
) -> None:
    """full, odometer and odometer-no-gating ride one drive (one physics truth, in the
    first variant's folder); each gives the numbers of its own drive alone, and every
    trial scores its aiding sensor's scale factor, gating or not."""
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    out = tmp_path / "c"
    variants = ["full", "odometer", "odometer-no-gating"]
    run_campaign_command([sc], [3], variants, out, keep_logs=True, progress=None)
    summaries = {v: json.loads((_trial(out, v, 3) / "summary.json").read_text()) for v in variants}
    assert (_trial(out, "full", 3) / "truth_physics.npz").exists()
    assert not (_trial(out, "odometer", 3) / "truth_physics.npz").exists()
    assert summaries["odometer-no-gating"]["aiding"] == "odometer"
    for v, sensor in (("full", "radar"), ("odometer", "odometer")):
        state = summaries[v]["states"][f"{sensor}_scale_factor"]
        assert state["error"] is not None and math.isfinite(state["error"]), v
    assert summaries["odometer-no-gating"]["states"]["odometer_scale_factor"]["error"] is not None
    for v in ("odometer", "odometer-no-gating"):
        live = run_scenario(
            with_overrides(sc, **VARIANTS[v]),
            seed=3,
            out_dir=tmp_path / f"live-{v}",
            record=False,
            save_physics_truth=False,
        )
        for key in ("misalignment_error_arcmin", "misalignment_sigma_arcmin", "states"):
            assert summaries[v][key] == live[key], (v, key)


@pytest.mark.slow
def test_kept_drives_are_replayed_per_drive_setting(tmp_path: Path) -> None:
    """A campaign on kept drives replays, for each variant, the drive kept with that
    variant's drive settings: nervous-driver its nervous drive (under that name or under
    nervous-driver+no-gating, which drives the same car), full its own; each replay gives
    the numbers of the trial that drove it."""
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    first = tmp_path / "first"
    run_campaign_command(
        [sc], [2], ["full", "nervous-driver"], first, keep_logs=True, progress=None
    )
    again = tmp_path / "again"
    variants = ["full", "nervous-driver+no-gating", "nervous-driver"]
    run_campaign_command([sc], [2], variants, again, drives=first, progress=None)
    rows = {
        v: json.loads((_trial(first, v, 2) / "summary.json").read_text())
        for v in ("full", "nervous-driver")
    }
    table = {r["variant"]: r for r in pq.read_table(again / "trials.parquet").to_pylist()}
    err = "error_up_arcmin"
    assert rows["full"]["misalignment_error_arcmin"]["up"] != pytest.approx(
        rows["nervous-driver"]["misalignment_error_arcmin"]["up"], abs=1e-6
    )  # two different drives ...
    for replayed, driven in (("full", "full"), ("nervous-driver", "nervous-driver")):
        assert table[replayed][err] == pytest.approx(
            rows[driven]["misalignment_error_arcmin"]["up"], rel=1e-9
        )  # ... each replayed as it was driven
    assert table["nervous-driver+no-gating"][err] == pytest.approx(table["nervous-driver"][err])
