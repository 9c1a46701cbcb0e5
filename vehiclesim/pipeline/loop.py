"""The run loop: frames -> alignment sessions -> sinks, for one filter or several on one
drive.

A :class:`Lane` is one filter on the drive: where its fine alignment starts, its model,
its sinks and, once the start hands over, its session. :func:`drive_lanes` feeds every
frame to every lane in turn, so filters that differ only in their settings (the gating,
the constraint, the aiding sensor) share one drive of the car: the same samples, one
PyBullet run. A source may hand on a :class:`~vehiclesim.pipeline.frames.FrameBlock` of
frames instead (a replay, a live run): a lane whose sinks need no frame or take blocks
whole then gives it to its session whole, which runs the IMU samples in compiled calls.
A lane that raises is closed (its sinks with ``None``) and left behind; the others go
on. :func:`drive` is the loop of one filter, raising what its lane raised.
"""

from __future__ import annotations

import contextlib
import gc
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from align.aligner_config import AlignerConfig
from vehiclesim.pipeline.frames import Frame, FrameBlock, RunResult, Sink, at_end, rows_to_end
from vehiclesim.pipeline.session import (
    AlignmentSession,
    CoarseAlignmentError,
    Start,
    StaticStart,
)


@dataclass
class Lane:
    """One filter on a drive (see the module docstring). ``error``: what ended it early."""

    start: Start
    config: AlignerConfig
    sinks: list[Sink]
    session: AlignmentSession | None = None
    error: Exception | None = None
    closed: bool = field(default=False, repr=False)

    def feed(self, frame: Frame, imu_rate_hz: float) -> None:
        """The frame to the sinks, through the start's hand-over to the session, its
        estimate (if this frame makes one) to the sinks."""
        for sink in self.sinks:
            sink.on_frame(frame)
        self._step(frame, imu_rate_hz)

    def _step(self, frame: Frame, imu_rate_hz: float) -> None:
        """The frame through the start's hand-over to the session; its estimate (if it
        makes one) to the sinks."""
        consumed = False
        if self.session is None:
            nav0, consumed = self.start.offer(frame)
            if nav0 is not None:
                self.session = AlignmentSession(self.config, nav0, imu_rate_hz)
        if self.session is not None and not consumed:
            estimate = self.session.step(frame)
            if estimate is not None:
                for sink in self.sinks:
                    sink.on_estimate(estimate)

    def feed_block(self, block: FrameBlock, imu_rate_hz: float) -> None:
        """The block's frames as :meth:`feed` takes them: to the sinks that need frames
        whole, by their ``on_block`` (frame by frame through :meth:`feed` if one has
        none); to the start one by one until the session has started, from there the
        rest in one piece
        (:meth:`~vehiclesim.pipeline.session.AlignmentSession.step_block`)."""
        takers = [sink for sink in self.sinks if getattr(sink, "needs_frames", True)]
        if not all(hasattr(sink, "on_block") for sink in takers):
            for frame in block.frames():
                self.feed(frame, imu_rate_hz)
            return
        for sink in takers:
            sink.on_block(block)  # type: ignore[attr-defined]
        j = 0
        while j < len(block) and self.session is None:
            self._step(block.frame(j), imu_rate_hz)
            j += 1
        if self.session is not None and j < len(block):
            for estimate in self.session.step_block(block.part(j)):
                for sink in self.sinks:
                    sink.on_estimate(estimate)

    def finish(self, t_end: float) -> RunResult | Exception:
        """The lane's end at ``t_end`` (s): its result, or what stopped it; the sinks
        closed either way."""
        if self.error is None:
            try:
                if self.session is None:
                    raise CoarseAlignmentError(_no_handover(t_end, self.start))
                result = self.session.result(t_end)
                self.close(result)
                return result
            except Exception as err:
                self.error = err
        self.close(None)
        return self.error

    def close(self, result: RunResult | None) -> None:
        if not self.closed:
            self.closed = True
            for sink in self.sinks:
                sink.close(result)


def drive_lanes(
    frames: Iterable[Frame | FrameBlock],
    lanes: list[Lane],
    imu_rate_hz: float,
    end_s: float = math.inf,
) -> list[RunResult | Exception]:
    """Every frame (or block of frames) to every lane until the frame at ``end_s`` (s);
    per lane, in order, its result or the exception that ended it. An error of the
    frames' source ends every lane (their sinks closed with ``None``) and is raised."""
    t = math.nan
    try:
        with _rarer_young_collections():
            for item in frames:
                if isinstance(item, FrameBlock):  # up to the frame at end_s
                    # (the sources' blocks end there already: a part would drop their steps)
                    stop = rows_to_end(item.t, end_s)
                    if stop < len(item):
                        item = item.part(0, stop)
                    if not len(item):
                        continue
                    t = float(item.t[-1])
                else:
                    t = item.t
                going = [lane for lane in lanes if lane.error is None]
                if not going:
                    break
                for lane in going:
                    try:
                        if isinstance(item, FrameBlock):
                            lane.feed_block(item, imu_rate_hz)
                        else:
                            lane.feed(item, imu_rate_hz)
                    except Exception as err:  # this filter's failure, not the drive's
                        lane.error = err
                        lane.close(None)
                if at_end(t, end_s):  # also before the hand-over: a source may never end
                    break
    except BaseException:
        for lane in lanes:
            lane.close(None)
        raise
    return [lane.finish(t) for lane in lanes]


@contextlib.contextmanager
def _rarer_young_collections() -> Iterator[None]:
    """Python's cyclic garbage collector less often while the loop runs. The loop makes
    hundreds of thousands of short-lived messages and frames (no cycles among them); at
    the default threshold of 700 allocations their young collections also trigger full
    ones over everything alive, a replay's whole sensor block among it. At 10,000 the
    collector still runs: the 600 s replay's process then makes 3 full collections
    instead of 6, its 120,001 frames alone take 0.55 s instead of 0.77 s, and the whole
    replay 0.2-0.3 s less of its 5 s (the same peak memory)."""
    young, *older = gc.get_threshold()
    gc.set_threshold(max(young, _YOUNG_THRESHOLD), *older)
    try:
        yield
    finally:
        gc.set_threshold(young, *older)


_YOUNG_THRESHOLD = 10_000


def drive(
    frames: Iterable[Frame | FrameBlock],
    start: Start,
    config: AlignerConfig,
    imu_rate_hz: float,
    sinks: list[Sink],
    end_s: float = math.inf,
) -> RunResult:
    """The loop of one filter (:func:`drive_lanes` with one lane); raises what it raised."""
    (out,) = drive_lanes(frames, [Lane(start, config, sinks)], imu_rate_hz, end_s)
    if isinstance(out, Exception):
        raise out
    return out


def _no_handover(t: float, start: Start) -> str:
    text = f"the data end at t = {t:.2f} s, before the fine alignment could start"
    if isinstance(start, StaticStart):
        text += (
            f" (static coarse alignment over the first {start.duration_s:g} s; give "
            "the initial navigation state, log.json initial_nav, or a shorter coarse_s)"
        )
    return text
