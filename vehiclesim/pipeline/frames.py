"""What flows through a run: frames in, estimates out, and the sinks that consume both.

A :class:`Frame` is one instant: its time, the sensor messages stamped with it and, when
a truth exists, the :class:`FrameTruth` that scores the filter and draws the car. Sources
(PyBullet, an analytic motion, a saved truth, a recorded log) produce frames; the
alignment session turns them into :class:`Estimate` records at the filter's output rate;
sinks (logs, table, recording, summary, progress) consume frames and estimates, and end
with the run's :class:`RunResult` (or ``None`` when the run failed).

Frames: ``C_b_n`` IMU to ENU; positions ``*_w`` in the flat world frame w (x East,
y North, z Up, m, about the run's origin); ``C_m_w`` vehicle frame to w.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from align.aligner import AlignerEstimate
from align.messages import BaroSample, ImuSample, SpeedSample
from vehiclesim.truth.truth_row import TruthRow

Message = ImuSample | SpeedSample | BaroSample


@dataclass(frozen=True, slots=True)
class FrameTruth:
    """The truth at one instant, as far as the source knows it.

    C_b_n   : (3, 3) true IMU attitude
    imu_w   : (3,) m, IMU point in w (for the truth path)
    row     : the full physics truth (None on a log: only ``truth.csv``'s columns)
    car_w, C_m_w : (3,), (3, 3) the m origin and the vehicle frame in w (None on a log)
    baro_bias_true : m, the barometer's true bias at its latest sample (None on a log)
    scale_factors_true : each speed sensor's true scale-factor error now, by source
              ("radar", "odometer"; None on a log), so that filters of either aiding
              score on one drive
    """

    C_b_n: np.ndarray
    imu_w: np.ndarray
    row: TruthRow | None = None
    car_w: np.ndarray | None = None
    C_m_w: np.ndarray | None = None
    baro_bias_true: float | None = None
    scale_factors_true: Mapping[str, float] | None = None


@dataclass(frozen=True, slots=True)
class Frame:
    """One instant ``t`` (s): the messages stamped with it, in source order, and its truth.

    ``truth_source`` is the truth, None, or a function that makes it, called on the
    first read of :attr:`truth` (a replay makes 200 frames a second and its consumers
    read the truth of 10)."""

    t: float
    messages: Sequence[Message]
    truth_source: FrameTruth | Callable[[], FrameTruth] | None

    @property
    def truth(self) -> FrameTruth | None:
        source = self.truth_source
        if source is None or isinstance(source, FrameTruth):
            return source
        truth = source()
        object.__setattr__(self, "truth_source", truth)  # made once
        return truth


@dataclass(frozen=True, eq=False)
class StepTruths:
    """Every physics step of a block's span, those without a message too, for the sinks
    that look at each (a recording draws the car's pose at its rate and marks take-offs
    and slides): ``t`` (k,) s, ``airborne`` (k,) bool, ``side_slip_deg`` (k,), ``v_n``
    (k, 3) m/s ENU of the m origin, and ``pose(i)``: step i's row, m origin ``car_w``
    (3,) and vehicle frame ``C_m_w`` (3, 3) in w."""

    t: np.ndarray
    airborne: np.ndarray
    side_slip_deg: np.ndarray
    v_n: np.ndarray
    pose: Callable[[int], tuple[TruthRow, np.ndarray, np.ndarray]]

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True, eq=False)
class FrameBlock:
    """Consecutive frames in columns, for consumers that take a block at once (the
    alignment session hands runs of IMU samples to the aligner in compiled calls).

    Frame ``j`` at ``t[j]`` (s) carries ``others[j]``, its speed and barometer messages
    in the order the filter sees them, and then, where ``has_imu[j]``, the IMU sample
    ``dtheta_b[j]`` (rad), ``dv_b[j]`` (m/s) ending at ``t[j]`` (NaN rows elsewhere);
    ``truth(offset + j)`` makes its truth; ``truth_rows``: whether those carry the
    physics truth row (a saved truth's do, a log's do not); ``steps``: every physics step
    since the block before, up to this block's last frame (None: only the frames' own
    truths; a part of a block has none). :meth:`frames` gives the same frames one by
    one, for every other consumer. ``t`` (n,), ``has_imu`` (n,) bool, ``dtheta_b`` and
    ``dv_b`` (n, 3) float64 in C order.
    """

    t: np.ndarray
    has_imu: np.ndarray
    dtheta_b: np.ndarray
    dv_b: np.ndarray
    others: Sequence[Sequence[Message]]
    truth: Callable[[int], FrameTruth | None]
    truth_rows: bool = True
    offset: int = 0
    steps: StepTruths | None = None

    def __len__(self) -> int:
        return len(self.t)

    def truth_at(self, j: int) -> FrameTruth | None:
        return self.truth(self.offset + j)

    def frame(self, j: int) -> Frame:
        messages: list[Message] = list(self.others[j])
        t = float(self.t[j])
        if self.has_imu[j]:
            messages.append(ImuSample(t, self.dtheta_b[j], self.dv_b[j]))
        return Frame(t, messages, functools.partial(self.truth, self.offset + j))

    def frames(self) -> Iterator[Frame]:
        return map(self.frame, range(len(self)))

    def part(self, start: int, stop: int | None = None) -> FrameBlock:
        """Frames ``start`` to ``stop`` (exclusive; None: to the end)."""
        cut = slice(start, stop)
        return FrameBlock(
            self.t[cut],
            self.has_imu[cut],
            self.dtheta_b[cut],
            self.dv_b[cut],
            self.others[cut],
            self.truth,
            self.truth_rows,
            self.offset + start,
        )


END_TOLERANCE_S = 1e-9
"""A run to ``end_s`` ends at its first step at ``end_s`` to this (steps of 1/400 s summed
from 0 miss a round end time by rounding)."""


def at_end(t: float, end_s: float) -> bool:
    """Whether a step at ``t`` (s) is a run's last or beyond it."""
    return t >= end_s - END_TOLERANCE_S


def rows_to_end(t: np.ndarray, end_s: float) -> int:
    """How many of the ascending times ``t`` (s) a run to ``end_s`` takes: those before
    the first :func:`at_end`, and that one (``len(t) + 1`` when none is)."""
    return int(np.searchsorted(t, end_s - END_TOLERANCE_S, side="left")) + 1


BLOCK_FRAMES = 256
"""Frames in each part of a replay's block (about 1.3 s at 200 Hz): several filters on one
drive take turns (and write their files) at least that often."""


def one_instant(messages: list[Message]) -> list[Message]:
    """The messages of one instant in the order the filter must see them: aiding and
    barometer first, the IMU last, so the update the IMU step triggers at t uses the
    speed measured at t (not the one before), whatever order the sources delivered."""
    if len(messages) < 2:  # most instants: the IMU alone
        return messages
    return sorted(messages, key=lambda m: isinstance(m, ImuSample))


def frames_of(items: Iterable[Frame | FrameBlock]) -> Iterator[Frame]:
    """The frames of a source's items, blocks taken apart."""
    for item in items:
        if isinstance(item, FrameBlock):
            yield from item.frames()
        else:
            yield item


@dataclass(frozen=True, slots=True)
class Health:
    """The filter's health signals at an estimate (:mod:`align.health`).

    test_ratio   : per measurement, NIS / gate of its update since the previous estimate
                   (NaN when it had none): under 0.5 normal, over 1 rejected
    updates, over_half, over_one : per measurement, updates so far with a test ratio, and
                   how many had it above 0.5 and above 1
    vibration    : (coning rad^2, hf_delta_angle rad, hf_delta_velocity m/s), the IMU
                   vibration metrics (low-pass, :data:`align.health.VIBRATION_TAU_S`)
    """

    test_ratio: dict[str, float]
    updates: dict[str, int]
    over_half: dict[str, int]
    over_one: dict[str, int]
    vibration: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Estimate:
    """The filter after an IMU step at its output rate.

    filter   : the aligner's estimates and sigmas
    error    : (3,) rad, true residual misalignment E, N, U (None without truth)
    P_phi    : (3, 3) rad^2, the attitude block of the covariance
    sins_llh, dr_llh : (lat rad, lon rad, h m) of the SINS and the DR
    truth    : the frame's truth (None without)
    events   : (t, text, level) raised by the filter since the previous estimate
    health   : test ratios and vibration metrics (None from a source that has none)
    dk_true  : the aiding sensor's true scale-factor error now (None without that truth)
    """

    filter: AlignerEstimate
    error: np.ndarray | None
    P_phi: np.ndarray
    sins_llh: tuple[float, float, float]
    dr_llh: tuple[float, float, float]
    truth: FrameTruth | None
    events: tuple[tuple[float, str, str], ...]
    health: Health | None = None
    dk_true: float | None = None

    @property
    def t(self) -> float:
        return self.filter.t


@dataclass(frozen=True, slots=True)
class RunResult:
    """How a run ended: the final filter state, the last scored error and truth of the
    scale factor, the faults the filter counted, the simulated end time, and what makes
    the result unusable (``failures``: empty for an honest result), and the covariance's
    health over the run (:func:`vehiclesim.pipeline.session.covariance_health`)."""

    t_end: float
    final: AlignerEstimate
    error: np.ndarray | None
    dk_true: float | None
    faults: dict[str, int]
    failures: tuple[str, ...] = ()
    covariance_asymmetry: float = 0.0  # largest over the run (correlation matrix)
    covariance_min_eigenvalue: float = 1.0  # smallest over the run (correlation matrix)


class Sink(Protocol):
    """Consumes a run as it goes. ``close(None)`` means the run failed: a sink then keeps
    what it wrote readable and claims nothing. ``needs_frames`` False: ``on_frame`` does
    nothing; a sink that needs them may still take a :class:`FrameBlock` whole if it has
    an ``on_block(block)`` (``on_frame`` for each of its frames, and for each physics step
    of its ``steps`` where it carries them). A lane whose sinks all do either takes a
    source's blocks without making their frames."""

    needs_frames: bool

    def on_frame(self, frame: Frame) -> None: ...

    def on_estimate(self, estimate: Estimate) -> None: ...

    def close(self, result: RunResult | None) -> None: ...
