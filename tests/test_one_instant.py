"""Messages of one instant are handled as one instant: the filter update that an IMU step
at t triggers uses the speed measured at t, whatever order the sources deliver them in.

Before this held, every update used the speed of the previous radar sample (20 ms old):
on an error-free log the level errors stayed at 2" / 1.3" and the forward accelerometer
bias estimate at 7 micro-g, instead of converging; stamping the speed 0.1 ms earlier
changed the result.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from vehiclesim.pipeline import align_log, run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft


@pytest.fixture(scope="module")
def error_free_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    # 120 s: at 60 s the forward bias estimate was still leaving its 1 deg start (-3.3
    # micro-g with the constraint's slip noise at the spread of the slip, -2.4 with it at
    # the slip's full size; -0.5 and -0.1 at 120 s), while the bug stayed at 7
    sc = with_overrides(load_scenario("smoke"), duration_s=120.0, **{"sensors.ideal": True})
    motion = ft.VehicleMotion(
        forward=ft.Profile(c0=10.0, amp=2.0, freq_hz=0.02), yaw=ft.Profile(amp=0.4, freq_hz=0.03)
    )
    out = tmp_path_factory.mktemp("instant") / "live"
    summary = run_scenario(
        sc,
        seed=1,
        out_dir=out,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    return out, summary


def test_speed_stamped_slightly_earlier_gives_the_same_result(
    error_free_log: tuple[Path, dict], tmp_path: Path
) -> None:
    log, _ = error_free_log
    early = tmp_path / "early"
    shutil.copytree(log, early)
    lines = (early / "radar.csv").read_text().splitlines()
    rows = [f"{float(t) - 1e-4!r},{rest}" for t, rest in (r.split(",", 1) for r in lines[1:])]
    (early / "radar.csv").write_text("\n".join([lines[0], *rows]) + "\n")
    same = align_log(log, tmp_path / "same-replay", record=False)
    shifted = align_log(early, tmp_path / "early-replay", record=False)
    for axis in ("east", "north", "up"):
        # 0.1 ms of 10 m/s is 1 mm of DR travel: far below an arcsecond
        assert shifted["misalignment_error_arcmin"][axis] == pytest.approx(
            same["misalignment_error_arcmin"][axis], abs=1e-4
        )


def test_an_error_free_log_aligns_to_arcseconds_in_level(
    error_free_log: tuple[Path, dict], tmp_path: Path
) -> None:
    _, live = error_free_log
    replay = align_log(error_free_log[0], tmp_path / "replay", record=False)
    for s in (live, replay):
        for axis in ("east", "north"):
            assert abs(s["misalignment_error_arcmin"][axis]) < 3.0 / 60.0  # 3 arcsec
        for ax in ("x", "y"):  # horizontal biases, micro-g (before: -7 on x)
            assert abs(s["accel_bias_ug"]["estimate"][ax]) < 3.0, s["accel_bias_ug"]
