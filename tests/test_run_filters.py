"""Several filters on one drive: each lane ends on its own, and only filter settings
may differ between them (the identity with a drive per filter is in
``test_campaign_drives.py``)."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from pathlib import Path

import pytest

from vehiclesim.pipeline import loop, run_filters
from vehiclesim.pipeline.session import CoarseAlignmentError
from vehiclesim.scenario import load_scenario, with_overrides


@pytest.mark.slow
def test_a_filter_that_fails_leaves_the_others_on_the_drive(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=4.0)
    # a static coarse alignment while the car pulls away fails in the middle of the drive
    never_starts = {"alignment.coarse": "static", "alignment.coarse_duration_s": 3.0}
    out = run_filters(
        sc,
        [({}, tmp_path / "a"), (never_starts, tmp_path / "b"), ({}, tmp_path / "c")],
        seed=5,
        record=False,
        save_physics_truth=False,
        physics_process=False,
    )
    assert isinstance(out[1], CoarseAlignmentError)
    assert "at rest" in str(out[1])
    assert not (tmp_path / "b" / "summary.json").exists()  # a failed filter claims nothing
    # the lanes either side finish, with the same numbers (one drive, one filter model)
    assert out[0]["status"] == "ok" and out[2]["status"] == "ok"
    assert out[0]["misalignment_error_arcmin"] == out[2]["misalignment_error_arcmin"]
    assert (tmp_path / "a" / "imu.csv").exists() and not (tmp_path / "c" / "imu.csv").exists()


def test_filters_that_would_change_the_car_are_refused(tmp_path: Path) -> None:
    sc = load_scenario("smoke")
    with pytest.raises(ValueError, match="'duration_s'.*alignment"):
        run_filters(sc, [({}, tmp_path / "a"), ({"duration_s": 3.0}, tmp_path / "b")])
    assert not (tmp_path / "a").exists()  # refused before any folder is made


def test_the_loop_collects_young_garbage_more_rarely_and_restores_the_threshold() -> None:
    """drive_lanes raises the collector's young threshold while it runs (see
    loop._rarer_young_collections) and gives back the caller's, also when the frames'
    source fails."""
    seen: list[int] = []

    def frames() -> Iterator[None]:
        seen.append(gc.get_threshold()[0])
        raise RuntimeError("source broke")
        yield  # a generator

    before = gc.get_threshold()
    gc.set_threshold(500, *before[1:])
    try:
        with pytest.raises(RuntimeError, match="source broke"):
            loop.drive_lanes(frames(), [], 200.0)
        assert seen == [10_000] and gc.get_threshold() == (500, *before[1:])
    finally:
        gc.set_threshold(*before)
