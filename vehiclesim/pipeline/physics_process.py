"""The PyBullet car in a second process, so the second core builds the truth, samples the
sensors, runs the filter and writes the outputs while the first steps the physics.

:class:`PhysicsProcessSource` is a truth source like
:class:`~vehiclesim.pipeline.sources.PhysicsSource`: the child process
(:mod:`vehiclesim.physics.state_stream`) runs the very same
:class:`~vehiclesim.physics.simulation.PhysicsSim` (same scenario, same seed) and sends
its chassis states in blocks, which arrive bit for bit, so a run gives the numbers of a
run in one process. The physics does not depend on the sensors or the filter, so nothing
flows back but the end; the pipe's buffer holds the child about one block ahead.

A failure in the child arrives as :class:`PhysicsProcessError` with its traceback; a
parent that closes the pipe or dies ends the child (its next write breaks).
"""

from __future__ import annotations

import math
import os
import queue
import subprocess
import sys
import threading
from collections.abc import Iterator

import numpy as np

from vehiclesim.physics.state_stream import HEADER, ROW_WIDTH, read_exact, unpack_block
from vehiclesim.pipeline.frames import at_end
from vehiclesim.pipeline.sources import Scenery, TruthBlock, TruthStep
from vehiclesim.scenario import Scenario
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.truth_log import TruthLog

QUEUED_BLOCKS = 8  # blocks of states the parent holds ahead of its loop (4 s of driving)


class PhysicsProcessError(RuntimeError):
    """The physics process failed; the message holds its traceback."""


class PhysicsProcessSource:
    """The PyBullet car driving the scenario in a child process (see the module
    docstring); ``truth_log`` (if given) keeps every step, in the parent. The child is
    ``python -m vehiclesim.physics.state_stream`` (not a multiprocessing fork or
    spawn: no re-import of the user's main script), writing to a pipe of its own
    (PyBullet prints to stdout)."""

    def __init__(self, scenario: Scenario, seed: int, truth_log: TruthLog | None) -> None:
        from vehiclesim.physics.car_step import vehicle_params
        from vehiclesim.physics.simulation import route_and_terrain
        from vehiclesim.physics.vehicle import VehicleParams

        params = vehicle_params(scenario, VehicleParams())
        route, terrain = route_and_terrain(scenario, seed, params)
        self.scenery: Scenery | None = Scenery(route, terrain)
        self._builder = TruthBuilder(scenario, truth_log)
        r, w = os.pipe()
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "vehiclesim.physics.state_stream", str(w), str(seed)],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                pass_fds=(w,),
            )
        finally:
            os.close(w)  # the child's end: its exit (or death) ends the pipe
        self._stream = os.fdopen(r, "rb", buffering=1 << 20)
        assert self._process.stdin is not None
        self._process.stdin.write(scenario.model_dump_json().encode())
        self._process.stdin.close()
        # a reader thread (blocked in read, it leaves the GIL to the loop) keeps a few
        # blocks queued, so the child never waits for the loop's slower moments
        self._queue: queue.Queue[np.ndarray | BaseException] = queue.Queue(QUEUED_BLOCKS)
        self._closing = threading.Event()
        self._reader = threading.Thread(target=self._read_all, name="physics-reader", daemon=True)
        self._reader.start()

    def _messages(self) -> Iterator[np.ndarray]:
        while True:
            head = read_exact(self._stream, HEADER.size)
            if head is None:
                code = self._process.wait(timeout=10.0)
                raise PhysicsProcessError(
                    f"the physics process ended (exit code {code}) without sending its states"
                )
            kind, n = HEADER.unpack(head)
            payload = read_exact(self._stream, n)
            if payload is None:
                raise PhysicsProcessError("the physics process ended in the middle of a message")
            if kind == b"E":
                raise PhysicsProcessError(f"the physics process failed:\n{payload.decode()}")
            # writable (a bytearray), as the arrays of a state in one process are
            yield np.frombuffer(bytearray(payload)).reshape(-1, ROW_WIDTH)

    def _read_all(self) -> None:
        try:
            for rows in self._messages():
                if not self._put(rows):
                    return
        except BaseException as err:  # handed to the loop, which raises it
            self._put(err)

    def _put(self, item: np.ndarray | BaseException) -> bool:
        while not self._closing.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def steps(self) -> Iterator[TruthStep]:
        while True:
            block = unpack_block(self._next_states())
            rows = self._builder.step_block(block)
            for i, row in enumerate(rows):
                yield TruthStep(row, block.p_w[i], block.C_m_w[i])

    def blocks(self, end_s: float = math.inf) -> Iterator[TruthBlock]:
        """The child's blocks as they come, the truth built a block at a time (and
        logged as :meth:`steps` logs it), up to the block with the step at ``end_s``
        (:func:`~vehiclesim.pipeline.frames.at_end`)."""
        while True:
            block = unpack_block(self._next_states())
            yield TruthBlock(self._builder.block_columns(block), block.p_w, block.C_m_w)
            if at_end(float(block.t[-1]), end_s):
                return

    def _next_states(self) -> np.ndarray:
        item = self._queue.get()
        if isinstance(item, BaseException):
            raise item
        return item

    def close(self) -> None:
        self._closing.set()
        if self._process.poll() is None:
            self._process.terminate()  # it never ends on its own: it drives on
        try:
            self._process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._reader.join(timeout=10.0)  # the child's end closed: the read ends
        self._stream.close()


def usable_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1
