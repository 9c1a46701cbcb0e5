"""Chassis states streamed out of a process: the child side of
:mod:`vehiclesim.pipeline.physics_process`, which runs
``python -m vehiclesim.physics.state_stream FD SEED`` with the scenario JSON on stdin.

A message is a header (kind: ``b"S"`` states or ``b"E"`` an error; payload bytes) and
its payload: for states, float64 rows of :data:`ROW_WIDTH` (:func:`pack_states`), which
:func:`unpack_block` turns back into the same chassis states bit for bit; for an error,
the child's traceback. The child writes to a pipe of its own (PyBullet prints to
stdout) and ends when the reader hangs up (its next write breaks).
"""

from __future__ import annotations

import contextlib
import json
import os
import struct
import sys
import traceback
from typing import BinaryIO

import numpy as np

from vehiclesim.scenario import parse_scenario
from vehiclesim.truth.types import ChassisBlock, ChassisState, WheelState

BLOCK_STEPS = 200  # chassis states per message: 0.5 s of a 400 Hz physics
# One chassis state as a row: t, p_w (3), v_w (3), C_m_w (9, row-major), omega_wm_m (3),
# then the four wheels' omega, load, in_contact (0 / 1), slip_ratio, slip_angle, steer.
ROW_WIDTH = 1 + 3 + 3 + 9 + 3 + 6 * 4
HEADER = struct.Struct("<cQ")


def pack_states(states: list[ChassisState]) -> np.ndarray:
    """Chassis states as rows (n, :data:`ROW_WIDTH`) float64."""
    # a column block at a time from the list of each field's arrays (2.4 us a state,
    # against 4.2 us for row-wise slices and a concatenate: the child's critical path)
    out = np.empty((len(states), ROW_WIDTH))
    out[:, 0] = [s.t for s in states]
    out[:, 1:4] = [s.p_w for s in states]
    out[:, 4:7] = [s.v_w for s in states]
    out[:, 7:16] = np.reshape([s.C_m_w for s in states], (-1, 9))  # row-major
    out[:, 16:19] = [s.omega_wm_m for s in states]
    # the WheelState fields in their order, each (n, 4)
    for k, field in enumerate(zip(*(s.wheels for s in states), strict=True)):
        out[:, 19 + 4 * k : 23 + 4 * k] = field
    return out


def unpack_block(rows: np.ndarray) -> ChassisBlock:
    """The chassis states of :func:`pack_states` rows as one block of arrays (the truth
    builder's :meth:`~vehiclesim.truth.builder.TruthBuilder.step_block` takes it)."""
    wheel = rows[:, 19:].reshape(-1, 6, 4)
    return ChassisBlock(
        rows[:, 0],
        rows[:, 1:4],
        rows[:, 4:7],
        rows[:, 7:16].reshape(-1, 3, 3),
        rows[:, 16:19],
        WheelState(
            wheel[:, 0], wheel[:, 1], wheel[:, 2] != 0.0, wheel[:, 3], wheel[:, 4], wheel[:, 5]
        ),
    )


def _write_message(out: BinaryIO, kind: bytes, payload: bytes) -> None:
    out.write(HEADER.pack(kind, len(payload)))
    out.write(payload)
    out.flush()


def read_exact(stream: BinaryIO, n: int) -> bytes | None:
    data = stream.read(n)
    return data if data is not None and len(data) == n else None


def physics_main(scenario_json: str, seed: int, out: BinaryIO, block: int = BLOCK_STEPS) -> None:
    """The child's loop: step the car and write blocks of states to ``out`` until the
    reader hangs up; a failure is written as an error message with its traceback."""
    try:
        from vehiclesim.physics.simulation import PhysicsSim

        sim = PhysicsSim(parse_scenario(json.loads(scenario_json)), seed)
        try:
            states = [sim.settle()]
            while True:
                while len(states) < block:
                    states.append(sim.step())
                _write_message(out, b"S", pack_states(states).tobytes())
                states = []
        finally:
            sim.close()
    except (BrokenPipeError, ConnectionResetError):
        pass  # the parent has what it wanted, or is gone
    except BaseException:  # everything else goes to the parent, named
        with contextlib.suppress(OSError):
            _write_message(out, b"E", traceback.format_exc().encode())


if __name__ == "__main__":  # the child: fd to write to, seed; the scenario JSON on stdin
    with contextlib.suppress(BrokenPipeError), os.fdopen(int(sys.argv[1]), "wb", 1 << 20) as out:
        physics_main(sys.stdin.read(), int(sys.argv[2]), out)
