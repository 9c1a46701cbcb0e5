"""Where frames come from: truth sources (PyBullet, an analytic motion, a saved physics
truth) through the virtual sensors, or a recorded sensor log.

A :class:`TruthStep` is one physics step: the truth row in our conventions plus the car's
pose in the flat world frame w for drawing; a :class:`TruthBlock` consecutive steps in
columns, which the live sources hand on too (:class:`BlockTruthSource`).
:mod:`vehiclesim.pipeline.sensing` turns either into frames through a
:class:`~vehiclesim.sensors.suite.SensorSuite`; :func:`log_frames` makes frames of a
recorded log's messages (grouped by time stamp) and its ``truth.csv``, :func:`log_blocks`
the same frames in :class:`~vehiclesim.pipeline.frames.FrameBlock` parts.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from align.messages import ImuSample
from align.rotations import rotation_matrix_from_quat
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.state_stream import BLOCK_STEPS, pack_states, unpack_block
from vehiclesim.physics.terrain import Terrain
from vehiclesim.pipeline.frames import (
    BLOCK_FRAMES,
    Frame,
    FrameBlock,
    FrameTruth,
    Message,
    at_end,
    one_instant,
    rows_to_end,
)
from vehiclesim.pipeline.sensing import block_frames, sensed_frames, steps_each
from vehiclesim.scenario import Scenario
from vehiclesim.sensors.suite import SensorSuite
from vehiclesim.truth.builder import TruthBuilder
from vehiclesim.truth.geodesy import Origin, local_xy
from vehiclesim.truth.truth_log import TruthColumns, TruthLog, truth_columns, truth_log_from_npz
from vehiclesim.truth.truth_row import TruthRow
from vehiclesim.truth.types import ChassisState


@dataclass(frozen=True, slots=True)
class TruthStep:
    """One physics step: ``row`` (our conventions), the m origin ``car_w`` (3,) m and the
    vehicle frame ``C_m_w`` (3, 3) in the flat world frame w."""

    row: TruthRow
    car_w: np.ndarray
    C_m_w: np.ndarray


@dataclass(frozen=True, slots=True)
class TruthBlock:
    """Consecutive physics steps as columns: the truth rows ``truth`` and per step what
    a :class:`TruthStep` holds beside its row, ``car_w`` (n, 3) m and ``C_m_w``
    (n, 3, 3)."""

    truth: TruthColumns
    car_w: np.ndarray
    C_m_w: np.ndarray

    def step(self, i: int) -> TruthStep:
        return TruthStep(self.truth.row(i), self.car_w[i], self.C_m_w[i])


@dataclass(frozen=True)
class Scenery:
    """What the recording draws around the car: the route and its terrain."""

    route: RoutePath
    terrain: Terrain


class PhysicsSource:
    """The PyBullet car driving the scenario; ``truth_log`` (if given) keeps every step."""

    def __init__(self, scenario: Scenario, seed: int, truth_log: TruthLog | None) -> None:
        from vehiclesim.physics.simulation import PhysicsSim  # starts a PyBullet client

        self.sim = PhysicsSim(scenario, seed)
        self.scenery: Scenery | None = Scenery(self.sim.route, self.sim.terrain)
        self._builder = TruthBuilder(scenario, truth_log)

    def steps(self) -> Iterator[TruthStep]:
        state = self.sim.settle()
        while True:
            yield _built(self._builder, state)
            state = self.sim.step()

    def blocks(self, end_s: float = math.inf) -> Iterator[TruthBlock]:
        """The steps of :meth:`steps` in blocks of up to :data:`BLOCK_STEPS`, the truth
        built a block at a time, up to the step at ``end_s`` (where the run loop stops,
        :func:`~vehiclesim.pipeline.frames.at_end`): no step is driven or logged past it."""
        states = [self.sim.settle()]
        while True:
            while len(states) < BLOCK_STEPS and not at_end(states[-1].t, end_s):
                states.append(self.sim.step())
            block = unpack_block(pack_states(states))
            yield TruthBlock(self._builder.block_columns(block), block.p_w, block.C_m_w)
            if at_end(states[-1].t, end_s):
                return
            states = [self.sim.step()]

    def close(self) -> None:
        self.sim.close()


class ChassisSource:
    """Chassis states from elsewhere (an analytic motion of :mod:`vehiclesim.truth.analytic`),
    starting at t = 0 and stepping at the physics rate."""

    scenery: Scenery | None = None

    def __init__(
        self, scenario: Scenario, states: Iterable[ChassisState], truth_log: TruthLog | None
    ) -> None:
        self._states = states
        self._builder = TruthBuilder(scenario, truth_log)

    def steps(self) -> Iterator[TruthStep]:
        for state in self._states:
            yield _built(self._builder, state)

    def close(self) -> None:
        pass


class SavedTruthSource:
    """The ``truth_physics.npz`` of an earlier run of the same scenario, step by step, or
    through the sensors a block at a time (:meth:`sensed`)."""

    scenery: Scenery | None = None

    def __init__(self, path: str | Path, origin: Origin) -> None:
        self.path = Path(path)
        self._origin = origin

    @functools.cached_property
    def truth(self) -> TruthColumns:
        return truth_columns(truth_log_from_npz(self.path))

    def steps(self) -> Iterator[TruthStep]:
        for row in self.truth.rows():
            yield TruthStep(row, local_xy(row.lat, row.lon, row.h, self._origin), row.C_m_n)

    def sensed(
        self, suite: SensorSuite, every_step: bool, end_s: float = math.inf
    ) -> Iterator[FrameBlock | Frame]:
        """The frames of :func:`sensed_frames` on :meth:`steps` up to ``end_s`` (s): the
        sensors a block at a time (:func:`block_frames`) on the rows up to ``end_s``,
        the frames that carry no message left out but the last, their steps handed on
        with the blocks if ``every_step`` (a recording looks at each); stepped where
        :func:`steps_each` says so."""
        if steps_each(suite, every_step):
            return sensed_frames(self.steps(), suite, self._origin)
        # the run loop stops at the first step at end_s: the rows up to it
        rows = self.truth.take(slice(0, rows_to_end(self.truth.scalars[:, 0], end_s)))
        return block_frames(rows, suite, self._origin, every_step)

    def close(self) -> None:
        pass


class TruthSource(Protocol):
    """What the run loop needs of a truth source: its steps, what the recording draws
    around the car (None: nothing), and close (PhysicsSource, ChassisSource,
    SavedTruthSource, :class:`~vehiclesim.pipeline.physics_process.PhysicsProcessSource`)."""

    scenery: Scenery | None

    def steps(self) -> Iterator[TruthStep]: ...

    def close(self) -> None: ...


@runtime_checkable
class BlockTruthSource(TruthSource, Protocol):
    """A truth source that also hands its steps on a block at a time, up to the step
    at ``end_s`` (:class:`PhysicsSource`,
    :class:`~vehiclesim.pipeline.physics_process.PhysicsProcessSource`)."""

    def blocks(self, end_s: float = math.inf) -> Iterator[TruthBlock]: ...


def _built(builder: TruthBuilder, state: ChassisState) -> TruthStep:
    return TruthStep(builder.step(state), state.p_w, state.C_m_w)


def log_frames(
    messages: list[Message], truth: dict[str, np.ndarray] | None, origin: Origin
) -> Iterator[Frame]:
    """A recorded log's messages (in time order) grouped by time stamp; the truth of an
    IMU instant comes from ``truth.csv`` where a row has that time (within 1 us)."""
    lookup = _TruthLookup(truth, origin)
    i = 0
    while i < len(messages):
        t = messages[i].t
        j = i + 1
        while j < len(messages) and messages[j].t == t:
            j += 1
        group = one_instant(messages[i:j])
        has_imu = any(isinstance(m, ImuSample) for m in group)
        yield Frame(t, group, lookup(t) if has_imu else None)
        i = j


def log_blocks(
    messages: list[Message], truth: dict[str, np.ndarray] | None, origin: Origin
) -> Iterator[FrameBlock | Frame]:
    """The frames of :func:`log_frames` in :class:`FrameBlock` parts of
    :data:`BLOCK_FRAMES` frames (a frame's truth made when it is read); a log with two
    IMU samples at one time stamp (a faulty clock) goes frame by frame, as
    :func:`log_frames` gives it."""
    if not messages:
        return
    t = np.array([m.t for m in messages], dtype=float)
    new = np.r_[True, t[1:] != t[:-1]]  # NaN starts a frame of its own, as in log_frames
    frame_of = np.cumsum(new) - 1
    is_imu = np.array([type(m) is ImuSample for m in messages])
    at_imu = frame_of[is_imu]
    if len(np.unique(at_imu)) != len(at_imu):
        yield from log_frames(messages, truth, origin)
        return
    times = t[new]
    has_imu = np.zeros(len(times), dtype=bool)
    has_imu[at_imu] = True
    dtheta_b, dv_b = np.full((len(times), 3), np.nan), np.full((len(times), 3), np.nan)
    imu = [m for m, k in zip(messages, is_imu.tolist(), strict=True) if k]
    dtheta_b[at_imu] = np.array([m.dtheta_b for m in imu], dtype=float).reshape(-1, 3)
    dv_b[at_imu] = np.array([m.dv_b for m in imu], dtype=float).reshape(-1, 3)
    others: list[list[Message]] = [[] for _ in range(len(times))]
    for k, m, imu_k in zip(frame_of.tolist(), messages, is_imu.tolist(), strict=True):
        if not imu_k:
            others[k].append(m)  # in the log's order, the IMU's after them (one_instant)
    truths = _LogTruths(_TruthLookup(truth, origin), times.tolist(), has_imu.tolist())
    block = FrameBlock(times, has_imu, dtheta_b, dv_b, others, truths, truth_rows=False)
    for start in range(0, len(block), BLOCK_FRAMES):
        yield block.part(start, start + BLOCK_FRAMES)


@dataclass(frozen=True)
class _LogTruths:
    """Frame ``j``'s truth in a log's block: that of its time where it has an IMU sample
    (None without, as :func:`log_frames` has it)."""

    lookup: _TruthLookup
    times: list[float]
    has_imu: list[bool]

    def __call__(self, j: int) -> FrameTruth | None:
        return self.lookup(self.times[j]) if self.has_imu[j] else None


class _TruthLookup:
    """t -> FrameTruth from ``truth.csv`` columns (exact time match), or None; the
    attitudes and positions converted for every row at once."""

    def __init__(self, truth: dict[str, Any] | None, origin: Origin) -> None:
        self._t: list[float] = []
        if truth is None or len(truth.get("t", [])) == 0:
            return
        self._t = np.asarray(truth["t"], dtype=float).tolist()
        # the scalar functions on whole columns: the same arithmetic, element by element
        q = np.stack([truth["q_w"], truth["q_x"], truth["q_y"], truth["q_z"]])
        self._C = np.moveaxis(rotation_matrix_from_quat(q), -1, 0)  # (N, 3, 3)
        lat, lon, h = (np.asarray(truth[k], dtype=float) for k in ("lat", "lon", "h"))
        self._imu_w = local_xy(lat, lon, h, origin).T  # type: ignore[arg-type]

    def __call__(self, t: float) -> FrameTruth | None:
        i = bisect.bisect_left(self._t, t - 1e-6)
        if i >= len(self._t) or abs(self._t[i] - t) > 1e-6:
            return None
        return FrameTruth(self._C[i], self._imu_w[i])
