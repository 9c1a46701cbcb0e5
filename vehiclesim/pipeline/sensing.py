"""The virtual sensors on a drive's truth steps, as frames: stepped
(:func:`sensed_frames`, each physics step through the
:class:`~vehiclesim.sensors.suite.SensorSuite`) or a block at a time, bit for bit the same
(:func:`block_frames` on a saved truth's columns, :func:`streamed_frames` on a live
source's :class:`~vehiclesim.pipeline.sources.TruthBlock`s), handed on in
:class:`~vehiclesim.pipeline.frames.FrameBlock` parts; :func:`steps_each` says where the
sensors must be stepped.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from vehiclesim.pipeline.frames import (
    BLOCK_FRAMES,
    Frame,
    FrameBlock,
    FrameTruth,
    Message,
    StepTruths,
    one_instant,
    rows_to_end,
)
from vehiclesim.sensors.suite import SensorSuite
from vehiclesim.truth.geodesy import Origin, local_xy
from vehiclesim.truth.truth_log import TruthColumns

if TYPE_CHECKING:  # the sources hand on what this module senses
    from vehiclesim.pipeline.sources import TruthBlock, TruthStep


def steps_each(suite: SensorSuite, every_step: bool) -> bool:
    """Whether the sensors must be stepped, not run a block at a time: a radar's beams
    follow every step, and faults act on each step's messages where a sink looks at
    every step (``every_step``: a recording)."""
    return suite.radar.tracks_every_step or (every_step and suite.faults is not None)


def sensed_frames(
    steps: Iterable[TruthStep], suite: SensorSuite, origin: Origin
) -> Iterator[Frame]:
    """Each truth step through the virtual sensors: the messages of that instant and the
    truth that scores them (both speed sensors' scale factors as drawn for this step)."""
    for step in steps:
        row = step.row
        imu_w = local_xy(row.imu_lat, row.imu_lon, row.imu_h, origin)
        messages = suite.step(None, row)
        e = suite.true_errors
        scale_factors = _scale_factors(e.radar.dK, e.odometer_scale_factor)
        truth = FrameTruth(
            row.C_b_n, imu_w, row, step.car_w, step.C_m_w, e.baro.bias.value, scale_factors
        )
        yield Frame(row.t, one_instant(messages), truth)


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
    the step at ``end_s`` (:func:`~vehiclesim.pipeline.frames.at_end`), as
    :func:`block_frames` makes them: the frames that carry a message, each sensor a block
    at a time going on from the one before,
    bit for bit, and the frame of the step at ``end_s`` (where the run loop stops, as
    stepping ends); ``every_step`` as there, each block's last step then a frame too."""
    for block in blocks:
        truth, car_w, C_m_w = block.truth, block.car_w, block.C_m_w
        n = rows_to_end(truth.scalars[:, 0], end_s)
        ending = n <= len(truth)
        if ending:
            rows = slice(0, n)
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
