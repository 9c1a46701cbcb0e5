"""Where frames come from: truth sources (PyBullet, an analytic motion, a saved physics
truth) through the virtual sensors, or a recorded sensor log.

A :class:`TruthStep` is one physics step: the truth row in our conventions plus the car's
pose in the flat world frame w for drawing. :func:`sensed_frames` turns truth steps into
frames through a :class:`~vehiclesim.sensors.suite.SensorSuite`; :func:`log_frames` makes
frames of a recorded log's messages (grouped by time stamp) and its ``truth.csv``. A saved
truth's replay (:func:`block_frames`), a live source's blocks of steps
(:class:`TruthBlock`, :func:`streamed_frames`) and a log (:func:`log_blocks`) can hand the
same frames on in :class:`~vehiclesim.pipeline.frames.FrameBlock` parts instead.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from align.messages import ImuSample
from align.rotations import rotation_matrix_from_quat
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.state_stream import BLOCK_STEPS, pack_states, unpack_block
from vehiclesim.physics.terrain import Terrain
from vehiclesim.pipeline.frames import Frame, FrameBlock, FrameTruth, Message, StepTruths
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
        built a block at a time, up to the step at ``end_s`` (to 1e-9 s, where the run
        loop stops): no step is driven or logged past it."""
        states = [self.sim.settle()]
        while True:
            while len(states) < BLOCK_STEPS and states[-1].t < end_s - 1e-9:
                states.append(self.sim.step())
            block = unpack_block(pack_states(states))
            yield TruthBlock(self._builder.block_columns(block), block.p_w, block.C_m_w)
            if states[-1].t >= end_s - 1e-9:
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
        # the run loop stops at the first step at end_s (to 1e-9 s): the rows up to it
        last = int(np.searchsorted(self.truth.scalars[:, 0], end_s - 1e-9, side="left"))
        rows = self.truth.take(slice(0, last + 1))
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


def steps_each(suite: SensorSuite, every_step: bool) -> bool:
    """Whether the sensors must be stepped, not run a block at a time: a radar's beams
    follow every step, and faults act on each step's messages where a sink looks at
    every step (``every_step``: a recording)."""
    return suite.radar.tracks_every_step or (every_step and suite.faults is not None)


def _built(builder: TruthBuilder, state: ChassisState) -> TruthStep:
    return TruthStep(builder.step(state), state.p_w, state.C_m_w)


def one_instant(messages: list[Message]) -> list[Message]:
    """The messages of one instant in the order the filter must see them: aiding and
    barometer first, the IMU last, so the update the IMU step triggers at t uses the
    speed measured at t (not the one before), whatever order the sources delivered."""
    if len(messages) < 2:  # most instants: the IMU alone
        return messages
    return sorted(messages, key=lambda m: isinstance(m, ImuSample))


def sensed_frames(
    steps: Iterable[TruthStep], suite: SensorSuite, origin: Origin
) -> Iterator[Frame]:
    """Each truth step through the virtual sensors: the messages of that instant and the
    truth that scores them (both speed sensors' scale factors as drawn for this step)."""
    for step in steps:
        row = step.row
        imu_w = local_xy(row.imu_lat, row.imu_lon, row.imu_h, origin)
        messages = suite.step(None, row)
        truth = _frame_truth(suite, row, imu_w, step.car_w, step.C_m_w)
        yield Frame(row.t, one_instant(messages), truth)


def _frame_truth(
    suite: SensorSuite, row: TruthRow, imu_w: np.ndarray, car_w: np.ndarray, C_m_w: np.ndarray
) -> FrameTruth:
    """A stepped frame's truth: the suite's true errors as they stand after its step."""
    e = suite.true_errors
    scale_factors = _scale_factors(e.radar.dK, e.odometer_scale_factor)
    return FrameTruth(row.C_b_n, imu_w, row, car_w, C_m_w, e.baro.bias.value, scale_factors)


def block_frames(
    truth: TruthColumns, suite: SensorSuite, origin: Origin, every_step: bool = False
) -> Iterator[FrameBlock | Frame]:
    """The frames of :func:`sensed_frames` on a saved truth's rows that carry a message,
    and the last row's (a fresh suite whose radar does not track every step), equal to
    them bit for bit: each sensor a block at a time on its own rows (the IMU's intervals
    in one compiled pass, :meth:`~vehiclesim.sensors.imu.VirtualImu.block_increments`;
    the others' :meth:`~vehiclesim.sensors.base.DecimatingSensor.sample_block`), handed
    on in :class:`FrameBlock` parts of :data:`BLOCK_FRAMES` frames (one by one where
    faults are injected: they act on each instant's messages). ``every_step``: each part
    carries every physics step since the part before (:class:`StepTruths`, for a
    recording). A frame's truth is made only when it is read (the sinks read 10 a
    second). The m origin of a frame's truth is that of the saved position
    (``local_xy``), its frame ``C_m_n``."""
    lat, lon, h = (truth.scalars[:, c] for c in (1, 2, 3))
    car_w = local_xy(lat, lon, h, origin).T  # type: ignore[arg-type]
    yield from _sensed_frames(truth, car_w, truth.C_m_n, suite, origin, every_step, True)


def streamed_frames(
    blocks: Iterable[TruthBlock],
    suite: SensorSuite,
    origin: Origin,
    end_s: float,
    every_step: bool = False,
) -> Iterator[FrameBlock | Frame]:
    """:func:`sensed_frames` on a live source's blocks (:class:`BlockTruthSource`) up to
    the step at ``end_s`` (to 1e-9 s), as :func:`block_frames` makes them: the frames
    that carry a message, each sensor a block at a time going on from the one before,
    bit for bit, and the frame of the step at ``end_s`` (where the run loop stops, as
    stepping ends); ``every_step`` as there, each block's last step then a frame too."""
    for block in blocks:
        truth, car_w, C_m_w = block.truth, block.car_w, block.C_m_w
        last = int(np.searchsorted(truth.scalars[:, 0], end_s - 1e-9, side="left"))
        ending = last < len(truth)
        if ending:
            rows = slice(0, last + 1)
            truth, car_w, C_m_w = truth.take(rows), car_w[rows], C_m_w[rows]
        yield from _sensed_frames(
            truth, car_w, C_m_w, suite, origin, every_step, every_step or ending
        )
        if ending:
            return


def _sensed_frames(
    truth: TruthColumns,
    car_w: np.ndarray,
    C_m_w: np.ndarray,
    suite: SensorSuite,
    origin: Origin,
    every_step: bool,
    last_row: bool,
) -> Iterator[FrameBlock | Frame]:
    """The frames of the suite's messages on ``truth``'s rows (``car_w``, ``C_m_w``: each
    row's m origin and vehicle frame in w), and the last row's frame if ``last_row``, in
    :data:`BLOCK_FRAMES` parts, each with its steps if ``every_step``; one by one
    through the suite's faults, if any (they act on each instant's messages, in a step's
    order), as stepping gives them."""
    block, others, index = _sensed_block(truth, suite, origin, car_w, C_m_w, last_row)
    if suite.faults is not None:
        if every_step:
            raise ValueError("faults act on each step's messages: step the sensors")
        for j in range(len(block)):
            frame = block.frame(j)  # its aiding messages, then its IMU sample (if any)
            aiding_j = others[j]
            # a step's order, which the faults' draws follow: the IMU first
            messages = suite.faults.apply([*frame.messages[len(aiding_j) :], *aiding_j])
            if messages or (last_row and j == len(block) - 1):
                yield Frame(frame.t, one_instant(messages), frame.truth_source)
        return
    for start in range(0, len(block), BLOCK_FRAMES):
        stop = min(start + BLOCK_FRAMES, len(block))
        part = block.part(start, stop)
        if every_step:  # the rows after the part before, up to this part's last frame
            first = 0 if start == 0 else index[start - 1] + 1
            part = replace(
                part, steps=_step_truths(truth, car_w, C_m_w, first, index[stop - 1] + 1)
            )
        yield part


def _step_truths(
    truth: TruthColumns, car_w: np.ndarray, C_m_w: np.ndarray, start: int, stop: int
) -> StepTruths:
    """The physics steps of ``truth``'s rows ``start`` to ``stop`` (exclusive)."""
    rows = slice(start, stop)
    return StepTruths(
        truth.scalars[rows, 0],
        truth.airborne[rows],
        truth.scalars[rows, 7],
        truth.v_n[rows],
        lambda i: (truth.row(start + i), car_w[start + i], C_m_w[start + i]),
    )


def _sensed_block(
    truth: TruthColumns,
    suite: SensorSuite,
    origin: Origin,
    car_w: np.ndarray,
    C_m_w: np.ndarray,
    last_row: bool,
) -> tuple[FrameBlock, list[list[Message]], list[int]]:
    """The suite's messages on ``truth``'s rows as one :class:`FrameBlock` of the rows
    that carry one (and the last, if ``last_row``), with each frame's aiding messages and
    its row; ``car_w``, ``C_m_w``: per row the m origin and the vehicle frame in w."""
    if suite.radar.tracks_every_step:
        raise ValueError("a radar with beam geometry tracks every step: use sensed_frames")
    n = len(truth)
    e = suite.true_errors
    dK_before, bias_before = e.radar.dK, e.baro.bias.value
    imu_rows, increments = suite.imu.block_increments(truth)
    sampled: dict[str, range] = {}
    aiding: list[tuple[range, list[Message]]] = []  # radar, odometer, barometer
    for sensor in (suite.radar, suite.odometer, suite.baro):
        rows = sampled[sensor.name] = sensor.sample_rows(n)
        aiding.append((rows, sensor.sample_block(truth, rows)))
    kept = [imu_rows, *(np.asarray(r, np.int64) for r, _ in aiding)]
    if last_row and n:
        kept.append(np.array([n - 1], np.int64))
    index = np.unique(np.concatenate(kept))
    others: list[list[Message]] = [[] for _ in range(len(index))]
    for rows, messages in aiding:
        for k, m in zip(np.searchsorted(index, rows).tolist(), messages, strict=True):
            others[k].append(m)
    at_imu = np.searchsorted(index, imu_rows)
    has_imu = np.zeros(len(index), dtype=bool)
    has_imu[at_imu] = True
    dtheta_b, dv_b = np.full((len(index), 3), np.nan), np.full((len(index), 3), np.nan)
    dtheta_b[at_imu], dv_b[at_imu] = increments[:, :3], increments[:, 3:]
    imu_lat, imu_lon, imu_h = (truth.scalars[index, c] for c in (4, 5, 6))
    truths = _BlockTruths(
        truth,
        index.tolist(),
        local_xy(imu_lat, imu_lon, imu_h, origin).T,  # type: ignore[arg-type]
        car_w[index],
        C_m_w[index],
        _held_at(sampled["baro"], e.baro.bias.latest, bias_before, index),
        _held_at(sampled["radar"], e.radar.scale_factor.latest, dK_before, index),
        e.odometer_scale_factor,
    )
    block = FrameBlock(truth.scalars[index, 0], has_imu, dtheta_b, dv_b, others, truths)
    return block, others, index.tolist()


BLOCK_FRAMES = 256
"""Frames in each part of a replay's block (about 1.3 s at 200 Hz): several filters on one
drive take turns (and write their files) at least that often."""


def _held_at(
    rows: range, latest: Callable[[int], list[float]], before: float, at: np.ndarray
) -> list[float]:
    """A sample-and-hold error at the rows ``at``: that of the sensor's last sample at or
    before each (``latest(k)``: its last k values, those of its samples at ``rows``;
    ahead of the first, ``before``)."""
    held = np.array([before, *latest(len(rows))])
    return held[np.searchsorted(np.asarray(rows), at, side="right")].tolist()


@dataclass(frozen=True)
class _BlockTruths:
    """The truths of a block's frames: ``self(j)`` that of frame ``j``, on the row
    ``rows[j]`` of ``truth``; per frame the IMU point, the m origin and the vehicle frame
    in w (frames, 3) and (frames, 3, 3), and the true barometer bias and radar scale
    factor then."""

    truth: TruthColumns
    rows: list[int]
    imu_w: np.ndarray
    car_w: np.ndarray
    C_m_w: np.ndarray
    baro_bias: list[float]
    radar_dK: list[float]
    odometer_scale_factor: float

    def __call__(self, j: int) -> FrameTruth:
        t, i = self.truth, self.rows[j]
        return FrameTruth(
            t.C_b_n[i],
            self.imu_w[j],
            t.row(i),
            self.car_w[j],
            self.C_m_w[j],
            self.baro_bias[j],
            _scale_factors(self.radar_dK[j], self.odometer_scale_factor),
        )


def _scale_factors(radar_dK: float, odometer: float) -> dict[str, float]:
    """:attr:`FrameTruth.scale_factors_true` of the two speed sensors' true errors."""
    return {"radar": radar_dK, "odometer": odometer}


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
