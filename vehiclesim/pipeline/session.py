"""The aligner fed frame by frame, from the coarse alignment's hand-over to the end.

A :class:`Start` decides when the fine alignment begins and from which navigation state:
a state known in advance (the given coarse error, or a log's ``initial_nav``), or the
static coarse alignment over the first seconds at rest (the frames of that period are
consumed by it). :class:`AlignmentSession` then passes each frame's messages to the
:class:`~align.aligner.Aligner` (only the configured aiding speed reaches it) and, after
an IMU step at the filter's output rate, scores it against the frame's truth. A block of
frames (:meth:`AlignmentSession.step_block`) gives the same bits, its runs of IMU samples
in compiled calls.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from align.aligner import Aligner, AlignerEstimate
from align.aligner_config import AlignerConfig
from align.coarse import motion_at_rest, static_coarse_alignment
from align.health import VibrationMetrics
from align.messages import BaroSample, ImuSample, SpeedSample
from align.rotations import rotvec_from_rotation_matrix
from align.strapdown import NavState
from compiled import jit
from vehiclesim.pipeline.frames import (
    Estimate,
    Frame,
    FrameBlock,
    FrameTruth,
    Health,
    Message,
    RunResult,
)


def covariance_health(P: np.ndarray, floor: float = -math.inf) -> tuple[float, float]:
    """(largest asymmetry, smallest eigenvalue) of the correlation matrix of ``P``: both
    free of the states' units. A covariance that stays symmetric and positive
    (semi-)definite keeps the first near 1e-16 and the second above about -1e-12; fully
    correlated blocks (phi and phi_D at the start) put the second near zero, not below.

    With a ``floor`` (a running minimum), ``floor`` itself stands for the eigenvalue when
    the correlation matrix less ``floor`` has a Cholesky factor, i.e. every eigenvalue is
    above it: a third of the cost of the eigenvalues, and the running minimum the same."""
    symmetric, asymmetry = _correlation_f(np.ascontiguousarray(P, dtype=float))
    if math.isfinite(floor) and _above_f(symmetric, floor):
        return asymmetry, floor
    return asymmetry, float(np.linalg.eigvalsh(symmetric)[0])


@jit
def _correlation_f(P: np.ndarray) -> tuple[np.ndarray, float]:
    """The correlation matrix of ``P``, symmetrised, and its largest asymmetry."""
    n = P.shape[0]
    d = np.sqrt(np.maximum(np.diag(P), 1e-300))
    out = np.empty((n, n))
    asymmetry = 0.0
    for i in range(n):
        for j in range(i, n):
            c_ij = P[i, j] / (d[i] * d[j])
            c_ji = P[j, i] / (d[j] * d[i])
            asymmetry = max(asymmetry, abs(c_ij - c_ji))
            out[i, j] = out[j, i] = 0.5 * (c_ij + c_ji)
    return out, asymmetry


@jit
def _above_f(S: np.ndarray, floor: float) -> bool:
    """Whether every eigenvalue of the symmetric ``S`` is above ``floor``: whether
    ``S - floor I`` has a Cholesky factor (every pivot positive; a NaN fails)."""
    n = S.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = S[j, j] - floor
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return True


def misalignment_rad(C_b_n_true: np.ndarray, C_b_n_est: np.ndarray) -> np.ndarray:
    """phi (3,) E, N, U of the estimate against the truth: ``C_est = (I - [phi x]) C_true``."""
    return rotvec_from_rotation_matrix(C_b_n_true @ C_b_n_est.T)


COVARIANCE_EIGENVALUE_FLOOR = -1e-9  # correlation matrix: rounding of exactly correlated
# blocks stays near -1e-15; a covariance that has lost definiteness goes far below


class KnownStart:
    """The fine alignment starts at the first frame from a state known in advance."""

    def __init__(self, nav: NavState) -> None:
        self.nav = nav

    def offer(self, frame: Frame) -> tuple[NavState | None, bool]:
        """(start state, whether the frame was consumed by the coarse alignment)."""
        return self.nav, False


class CoarseAlignmentError(ValueError):
    """The data cannot give a coarse alignment (the car moved during the static period)."""


@dataclass
class StaticStart:
    """Static coarse alignment over ``duration_s`` of IMU samples at rest, at the given
    position (rad, rad, m); the frame that completes the period is consumed by it. Raises
    :class:`CoarseAlignmentError` if the data show the car moving meanwhile."""

    duration_s: float
    lat: float
    lon: float
    h: float
    samples: list[ImuSample] = field(default_factory=list)
    speeds: list[tuple[float, float]] = field(default_factory=list)

    def offer(self, frame: Frame) -> tuple[NavState | None, bool]:
        for m in frame.messages:
            if isinstance(m, ImuSample):
                self.samples.append(m)
            elif isinstance(m, SpeedSample) and math.isfinite(m.speed):
                self.speeds.append((m.t, m.speed))
        if frame.t < self.duration_s - 1e-9:
            return None, True
        problem = motion_at_rest(self.samples, self.speeds)
        if problem is not None:
            raise CoarseAlignmentError(
                f"static coarse alignment over the first {self.duration_s:g} s needs the car "
                f"at rest, but the data show it moving: {problem}. Give the initial "
                "navigation state (log.json initial_nav) or a coarse period at standstill"
            )
        return static_coarse_alignment(self.samples, self.lat, self.lon, self.h), True


Start = KnownStart | StaticStart


class AlignmentSession:
    """The aligner, scored at its output rate; see the module docstring."""

    def __init__(self, config: AlignerConfig, initial_nav: NavState, imu_rate_hz: float) -> None:
        self.aligner = Aligner(config, initial_nav)
        self.config = config
        self.imu_per_output = max(1, round(imu_rate_hz / config.update_rate_hz))
        self.n_imu = 0
        self.n_aiding = 0  # speed samples of the configured aiding sensor passed on
        self._n_events = 0
        self._n_rejections = 0
        self._error: np.ndarray | None = None
        self._dk_true: float | None = None
        self.max_asymmetry = 0.0  # over the run, of the correlation matrix (see
        self.min_eigenvalue = np.inf  # covariance_health), checked at every estimate
        self.vibration = VibrationMetrics()  # fed with every IMU sample passed on
        self._ratio_n = dict(self.aligner.stats.test_ratio_n)  # updates at the previous estimate

    def step(self, frame: Frame) -> Estimate | None:
        """Feed the frame's messages; an :class:`Estimate` when an IMU step of this frame
        falls on the output rate."""
        imu_step = False
        for msg in frame.messages:
            if isinstance(msg, ImuSample):
                self.aligner.on_imu(msg)
                self.vibration.update(msg.t, msg.dtheta_b, msg.dv_b)
                self.n_imu += 1
                imu_step = True
            else:
                self._aiding(msg)
        if not imu_step or self.n_imu % self.imu_per_output:
            return None
        return self._estimate(frame.truth)

    def step_block(self, block: FrameBlock) -> Iterator[Estimate]:
        """:meth:`step` for each frame of ``block``, its estimates as they come, the same
        bits: the IMU samples up to the next estimate go to the aligner and the vibration
        metrics in one call each, with the speed and barometer messages between them
        (:meth:`~align.aligner.Aligner.on_imu_run`)."""
        has_imu, others, every = block.has_imu.tolist(), block.others, self.imu_per_output
        n, j = len(block), 0
        while j < n:
            if not has_imu[j]:
                for msg in others[j]:
                    self._aiding(msg)
                j += 1
                continue
            end = min(j + every - self.n_imu % every, n)
            if not all(has_imu[j:end]):
                end = has_imu.index(False, j)
            aiding = [self._passed_on(msgs) if msgs else () for msgs in others[j:end]]
            t, dtheta_b, dv_b = block.t[j:end], block.dtheta_b[j:end], block.dv_b[j:end]
            self.aligner.on_imu_run(t, dtheta_b, dv_b, aiding)
            self.vibration.update_block(t, dtheta_b, dv_b)
            self.n_imu += end - j
            j = end
            if self.n_imu % every == 0:
                yield self._estimate(block.truth_at(end - 1))

    def _takes(self, msg: Message) -> bool:
        """Whether the aligner takes ``msg``: a barometer sample, or a speed sample of the
        configured aiding sensor (the other speed sensor's are not the filter's)."""
        return isinstance(msg, BaroSample) or (
            isinstance(msg, SpeedSample) and msg.source == self.config.aiding
        )

    def _aiding(self, msg: SpeedSample | BaroSample) -> None:
        """A speed or barometer message to the aligner if it takes it (counted)."""
        if self._takes(msg):
            self.n_aiding += isinstance(msg, SpeedSample)
            self.aligner.on_aiding(msg)

    def _passed_on(self, msgs: Sequence[Message]) -> list[SpeedSample | BaroSample]:
        """The messages of a frame the aligner takes, its speed samples counted."""
        out = [m for m in msgs if self._takes(m)]
        self.n_aiding += sum(isinstance(m, SpeedSample) for m in out)
        return out  # type: ignore[return-value]

    def _estimate(self, truth: FrameTruth | None) -> Estimate:
        a = self.aligner
        asym, eig = covariance_health(a.P, self.min_eigenvalue)
        self.max_asymmetry = max(self.max_asymmetry, asym)
        self.min_eigenvalue = min(self.min_eigenvalue, eig)
        error = None if truth is None else misalignment_rad(truth.C_b_n, a.nav.C_b_n)
        known = None if truth is None else truth.scale_factors_true
        dk_true = None if known is None else known.get(self.config.aiding)
        self._error, self._dk_true = error, dk_true
        nav, dr = a.nav, a.dr
        return Estimate(
            a.estimate(),
            error,
            a.P[:3, :3].copy(),
            (nav.lat, nav.lon, nav.h),
            (dr.lat, dr.lon, dr.h),
            truth,
            self._new_events(),
            self._health(),
            dk_true,
        )

    def _health(self) -> Health:
        """Test ratios of the updates since the previous estimate, counts, vibration."""
        s = self.aligner.stats
        n = s.test_ratio_n
        ratio = {k: (s.test_ratio[k] if n[k] != self._ratio_n.get(k, 0) else math.nan) for k in n}
        self._ratio_n = dict(n)
        return Health(
            ratio,
            dict(n),
            dict(s.test_ratio_over_half),
            dict(s.test_ratio_over_one),
            self.vibration.values(),
        )

    def _new_events(self) -> tuple[tuple[float, str, str], ...]:
        a = self.aligner
        out = [(te, f"sensor fault: {text}", "WARN") for te, text in a.events[self._n_events :]]
        out += [
            (tr, f"rejected {name} update (NIS {nis:.1f})", "WARN")
            for tr, name, nis in a.stats.rejections[self._n_rejections :]
        ]
        self._n_events, self._n_rejections = len(a.events), len(a.stats.rejections)
        return tuple(out)

    def result(self, t_end: float) -> RunResult:
        """The run's end at ``t_end`` (s): final estimate, the last scored error and
        scale-factor truth, the faults counted, and the failures that make it unusable."""
        final = self.aligner.estimate()
        return RunResult(
            t_end,
            final,
            self._error,
            self._dk_true,
            dict(self.aligner.faults),
            self._failures(final),
            self.max_asymmetry,
            float(self.min_eigenvalue) if np.isfinite(self.min_eigenvalue) else 1.0,
        )

    def _failures(self, final: AlignerEstimate) -> tuple[str, ...]:
        out = []
        if not (np.isfinite(self.aligner.nav.C_b_n).all() and np.isfinite(final.phi_sigma).all()):
            out.append("the navigation solution is not finite at the end")
        if self.min_eigenvalue < COVARIANCE_EIGENVALUE_FLOOR or self.max_asymmetry > 1e-6:
            out.append(
                f"the covariance lost symmetry or definiteness (correlation matrix: "
                f"asymmetry {self.max_asymmetry:.1e}, smallest eigenvalue "
                f"{self.min_eigenvalue:.1e})"
            )
        if self.config.aiding and self.n_aiding == 0:
            out.append(
                f"no {self.config.aiding} speed sample reached the filter: the aiding "
                "stream never arrived"
            )
        return tuple(out)
