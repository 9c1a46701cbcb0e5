"""Run outputs on request: the sensor log as CSV or Parquet (both align to the same
result), no sensor log at all, and the physics-rate truth only when asked for."""

from __future__ import annotations

from pathlib import Path

import pytest

from vehiclesim.pipeline import align_log, run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft

STREAMS = ("imu", "radar", "odometer", "baro", "truth")


def _run(out: Path, **options: object) -> dict:
    sc = with_overrides(load_scenario("smoke"), duration_s=6.0)
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(amp=0.3, freq_hz=0.1))
    states = motion.states(sc.duration_s, sc.physics.rate_hz)
    return run_scenario(sc, seed=4, out_dir=out, record=False, chassis_source=states, **options)


@pytest.mark.slow
def test_parquet_and_csv_logs_align_alike(tmp_path: Path) -> None:
    live_csv = _run(tmp_path / "csv", sensor_logs="csv", save_physics_truth=False)
    live_pq = _run(tmp_path / "pq", sensor_logs="parquet", save_physics_truth=False)
    assert live_pq["misalignment_error_arcmin"] == live_csv["misalignment_error_arcmin"]
    for kind in STREAMS:
        assert (tmp_path / "csv" / f"{kind}.csv").exists()
        assert (tmp_path / "pq" / f"{kind}.parquet").exists()
        assert not (tmp_path / "pq" / f"{kind}.csv").exists()
    assert not (tmp_path / "pq" / "truth_physics.npz").exists()
    a = align_log(tmp_path / "csv", tmp_path / "csv-replay", record=False)
    b = align_log(tmp_path / "pq", tmp_path / "pq-replay", record=False)
    for key in ("misalignment_error_arcmin", "misalignment_sigma_arcmin", "rejected_updates"):
        assert a[key] == b[key], key  # float64 both ways: bit for bit the same filter run
    assert a["misalignment_error_arcmin"] is not None  # truth.parquet scored the replay


@pytest.mark.slow
def test_no_sensor_log_and_the_physics_truth_on_request(tmp_path: Path) -> None:
    _run(tmp_path / "bare", sensor_logs=None, save_physics_truth=False)
    names = {p.name for p in (tmp_path / "bare").iterdir()}
    assert names == {"summary.json", "alignment.csv", ".radar-align-run"}
    _run(tmp_path / "full", sensor_logs="csv", save_physics_truth=True)
    assert (tmp_path / "full" / "truth_physics.npz").exists()
    with pytest.raises(ValueError, match="sensor_logs 'xml'"):
        _run(tmp_path / "bad", sensor_logs="xml")
