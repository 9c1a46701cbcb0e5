"""A live run takes its physics steps a block at a time: the truth built, the sensors
sampled and the filter run on blocks (:func:`vehiclesim.pipeline.sensing.streamed_frames`),
with every step handed on for a recording. These tests drive the real PyBullet car both
ways (the other forced to step, as a radar's beams make it) and compare every file the
runs write: the same bytes, the summary to the bit, the recording table for table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from same_results import assert_same_results

from vehiclesim.pipeline import run_scenario
from vehiclesim.pipeline.session import AlignmentSession
from vehiclesim.scenario import load_scenario, with_overrides

CASES: dict[str, dict[str, object]] = {
    "known start": {},
    "static start": {
        "speed_profile": [
            {"t_s": 0.0, "speed_mps": 0.0},
            {"t_s": 2.5, "speed_mps": 0.0},
            {"t_s": 6.0, "speed_mps": 8.0},
        ],
        "alignment.coarse": "static",
        "alignment.coarse_duration_s": 2.0,
    },
    "faults": {
        "faults.radar_outliers": {"rate_per_s": 2.0, "times_s": [2.0], "magnitude_mps": 2.0},
        "faults.imu_gaps": [{"t_s": 3.0, "duration_s": 0.2}],
        "faults.baro_gaps": [{"t_s": 4.0, "duration_s": 0.5}],
    },
    # the last step has no IMU sample (the physics steps twice an IMU interval)
    "end between IMU samples": {"duration_s": 6.0025},
}


def _run(out: Path, changes: dict[str, object], physics_process: bool) -> None:
    sc = with_overrides(load_scenario("smoke"), **{"duration_s": 6.0, **changes})
    run_scenario(sc, seed=4, out_dir=out, record=False, physics_process=physics_process)


def _same_folders(a: Path, b: Path, physics: bool = True) -> None:
    assert_same_results(a, b)
    for name in ("imu.csv", "radar.csv", "odometer.csv", "baro.csv", "truth.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    if not physics:  # a replay saves no physics truth
        return
    with np.load(a / "truth_physics.npz") as x, np.load(b / "truth_physics.npz") as y:
        assert sorted(x.files) == sorted(y.files)
        for key in x.files:
            assert np.array_equal(x[key], y[key]), key


@pytest.fixture
def block_runs(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The lengths of the blocks the sessions take whole (AlignmentSession.step_block
    spied on)."""
    runs: list[int] = []
    run_block = AlignmentSession.step_block

    def spied(self: AlignmentSession, block):  # type: ignore[no-untyped-def]
        runs.append(len(block))
        return run_block(self, block)

    monkeypatch.setattr(AlignmentSession, "step_block", spied)
    return runs


def _force_stepping(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every run from here steps the sensors, as with a radar's beams."""
    import vehiclesim.pipeline.run as run_module
    import vehiclesim.pipeline.sources as sources_module

    for module in (run_module, sources_module):
        monkeypatch.setattr(module, "steps_each", lambda suite, every_step: True)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "physics_process"),
    [(case, False) for case in CASES] + [("known start", True), ("end between IMU samples", True)],
)
def test_a_live_run_in_blocks_writes_what_stepping_writes(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    block_runs: list[int],
    case: str,
    physics_process: bool,
) -> None:
    _run(tmp_path / "blocks", CASES[case], physics_process)
    if case != "faults":  # faults act on each instant: those frames go one by one
        assert sum(block_runs) > 500
    n_blocks = len(block_runs)
    _force_stepping(monkeypatch)
    _run(tmp_path / "steps", CASES[case], physics_process)
    assert len(block_runs) == n_blocks  # the second run stepped
    _same_folders(tmp_path / "blocks", tmp_path / "steps")
    summary = json.loads((tmp_path / "blocks" / "summary.json").read_text())
    assert summary["status"] == "ok"


def _recording(path: Path) -> dict[str, object]:
    """Every entity's table of ``recording.rrd`` on the simulated time (wall clock
    aside), read back with rerun's own reader."""
    import rerun.chunk as rrc

    store = rrc.RrdReader(path).stream().collect()
    entities = sorted(line.split()[0] for line in store.summary().splitlines() if line)
    tables = {e: store.reader(index="sim_time", contents=e).to_arrow_table() for e in entities}
    return {
        e: t.drop_columns([c for c in ("log_time",) if c in t.column_names])
        for e, t in tables.items()
    }


@pytest.mark.slow
@pytest.mark.parametrize("source", ["in process", "physics process", "saved truth"])
def test_a_recorded_run_in_blocks_records_what_stepping_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, block_runs: list[int], source: str
) -> None:
    """With its recording a run takes blocks too, each with every physics step since the
    block before (the recording's poses, jumps and slides): the recording's every entity
    equal, table for table, to stepping's, and the run's files as in the test above."""
    # a kicker at 40 m: the car takes off and lands at 12 m/s (events on single steps)
    sc = with_overrides(
        load_scenario("slip-jumps"),
        duration_s=8.0,
        speed_profile=[
            {"t_s": 0.0, "speed_mps": 0.0},
            {"t_s": 3.0, "speed_mps": 12.0},
            {"t_s": 8.0, "speed_mps": 12.0},
        ],
        **{"terrain.bumps": [{"s_m": 40.0, "height_m": 0.4, "length_m": 8.0}]},
    )
    saved = tmp_path / "drive"
    if source == "saved truth":
        run_scenario(sc, seed=3, out_dir=saved, record=False, sensor_logs=None)

    def run(out: Path) -> None:
        replay = saved / "truth_physics.npz" if source == "saved truth" else None
        pp = source == "physics process"
        run_scenario(sc, seed=3, out_dir=out, truth_replay=replay, physics_process=pp)

    run(tmp_path / "blocks")
    assert sum(block_runs) > 500
    n_blocks = len(block_runs)
    _force_stepping(monkeypatch)
    run(tmp_path / "steps")
    assert len(block_runs) == n_blocks
    _same_folders(tmp_path / "blocks", tmp_path / "steps", physics=source != "saved truth")
    a, b = (_recording(tmp_path / d / "recording.rrd") for d in ("blocks", "steps"))
    assert a.keys() == b.keys() and len(a) > 10
    events = a["/events"].column("/events:TextLog:text").to_pylist()  # type: ignore[attr-defined]
    assert ["jump: all wheels off the ground"] in events and ["landing"] in events
    for entity, table in a.items():
        assert table.equals(b[entity]), entity
