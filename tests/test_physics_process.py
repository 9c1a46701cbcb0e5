"""The PyBullet car in a second process: the states arrive bit for bit, a run gives the
numbers of a run in one process, and a child that fails or dies is reported."""

from __future__ import annotations

import io
import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from vehiclesim.physics.state_stream import (
    HEADER,
    ROW_WIDTH,
    pack_states,
    physics_main,
    unpack_block,
)
from vehiclesim.pipeline import run_scenario
from vehiclesim.pipeline.physics_process import PhysicsProcessError, PhysicsProcessSource
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth.truth_row import TruthRow
from vehiclesim.truth.types import ChassisState, WheelState


def _state(rng: np.random.Generator, t: float) -> ChassisState:
    four = [rng.normal(size=4) for _ in range(5)]
    wheels = WheelState(four[0], four[1], rng.random(4) > 0.5, four[2], four[3], four[4])
    p, v, w = (rng.normal(size=3) for _ in range(3))
    return ChassisState(t, p, v, rng.normal(size=(3, 3)), w, wheels)


def test_states_round_trip_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    states = [_state(rng, 0.0025 * k) for k in range(5)]
    rows = pack_states(states)
    assert rows.shape == (5, ROW_WIDTH)
    back = unpack_block(np.frombuffer(rows.tobytes()).reshape(-1, ROW_WIDTH))
    for i, a in enumerate(states):
        assert a.t == back.t[i]
        for name in ("p_w", "v_w", "C_m_w", "omega_wm_m"):
            np.testing.assert_array_equal(getattr(a, name), getattr(back, name)[i])
        for name in ("omega", "load", "in_contact", "slip_ratio", "slip_angle", "steer"):
            np.testing.assert_array_equal(getattr(a.wheels, name), getattr(back.wheels, name)[i])
    assert back.wheels.in_contact.dtype == bool


def test_a_block_of_states_builds_the_rows_of_stepping_them_one_by_one() -> None:
    """The physics process's states reach the truth builder a block at a time; every
    field of every row (and the builder's state after the block) must be what stepping
    the states one by one gives, bit for bit."""
    from vehiclesim.truth.builder import TruthBuilder
    from vehiclesim.truth.truth_log import TruthLog

    rng = np.random.default_rng(5)
    states = [_state(rng, 0.0025 * k) for k in range(7)]
    sc = load_scenario("smoke")
    log_one, log_block = TruthLog(), TruthLog()
    one, block = TruthBuilder(sc, log_one), TruthBuilder(sc, log_block)
    expected = [one.step(s) for s in states]
    rows = pack_states(states)
    got = block.step_block(unpack_block(rows[:3])) + block.step_block(unpack_block(rows[3:]))
    assert len(got) == len(expected)
    for a, b in zip(expected, got, strict=True):
        for name in TruthRow.__slots__:
            x, y = getattr(a, name), getattr(b, name)
            if isinstance(x, WheelState):
                for k in ("omega", "load", "in_contact", "slip_ratio", "slip_angle", "steer"):
                    np.testing.assert_array_equal(getattr(x, k), getattr(y, k))
            else:
                np.testing.assert_array_equal(x, y, err_msg=name)
                assert type(x) is type(y), name
    np.testing.assert_array_equal(log_one.data, log_block.data)
    assert block.last is got[-1]


def test_a_failing_child_writes_its_traceback() -> None:
    out = io.BytesIO()
    physics_main(json.dumps({"name": "bad", "duration_s": -1.0}), 1, out)
    kind, n = HEADER.unpack(out.getvalue()[: HEADER.size])
    assert kind == b"E"
    text = out.getvalue()[HEADER.size : HEADER.size + n].decode()
    assert "duration_s" in text and "Traceback" in text


def _smoke(duration_s: float = 4.0):
    return with_overrides(load_scenario("smoke"), duration_s=duration_s)


def test_a_run_with_its_physics_in_a_second_process_gives_the_same_numbers(tmp_path: Path) -> None:
    sc = _smoke()
    one, two = (
        run_scenario(
            sc,
            seed=5,
            out_dir=tmp_path / str(pp),
            record=False,
            save_physics_truth=False,
            sensor_logs=None,
            physics_process=pp,
        )
        for pp in (False, True)
    )
    for key in ("misalignment_error_arcmin", "misalignment_sigma_arcmin"):
        assert one[key] == two[key], key
    assert (tmp_path / "True" / "alignment.csv").read_bytes() == (
        tmp_path / "False" / "alignment.csv"
    ).read_bytes()


def test_a_child_that_dies_is_reported_and_close_leaves_no_process() -> None:
    sc = _smoke(60.0)
    source = PhysicsProcessSource(sc, 5, None)
    steps = source.steps()
    first = next(steps)
    assert first.row.t == 0.0
    os.kill(source._process.pid, signal.SIGKILL)
    with pytest.raises(PhysicsProcessError, match="exit code -9"):
        for _ in steps:
            pass
    source.close()
    assert source._process.poll() is not None


def test_close_ends_a_child_that_is_still_driving() -> None:
    source = PhysicsProcessSource(_smoke(60.0), 5, None)
    next(source.steps())
    source.close()
    assert source._process.poll() is not None
    assert not source._reader.is_alive()
