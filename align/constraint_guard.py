"""When the non-holonomic constraint is left out (a slide) and when its rejections mean
the filter, not the car, is wrong (a lock-out).

The constraint says the rear axle moves along the vehicle axis; a slide breaks it, and
the gate alone does not see a slow slide while the heading is uncertain (slip-side seed
101: the rear axle drifted to 1.29 m/s over 9 s, the innovation's own sigma was 0.14 m/s,
and each 0.1 m/s that passed turned the heading by about 28'). A constraint rejected at
every update for seconds on a straight is the opposite case: a velocity the filter is
wrong about and sure of, which nothing else observes. Velocities in m/s in the vehicle
frame m (x right, y forward, z up); the residual is the constraint's lateral innovation.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from align import error_model as em
from align import kalman
from align.constraint import ConstraintDeviation
from align.units import G0

if TYPE_CHECKING:
    from align.aligner_config import AlignerConfig
    from align.linearization import LinearizationPoint
    from align.measurements import Measurement


def slide_threshold(
    window_s: float,
    sigma_lateral: float,
    sigma_roll: float,
    sigma_bias_x: float,
    sigma_heading: float,
    a_forward: float,
    gravity: float = G0,
) -> float:
    """Three sigma of how much the constraint's lateral residual may change over
    ``window_s`` by the IMU's integration alone when the car does not slide, m/s: the
    constraint's own error at both ends (``sigma_lateral``, m/s) and what the filter's
    own uncertainty makes of the window: a roll tilt error turns gravity sideways
    (``sigma_roll``, rad), the lateral accelerometer bias (``sigma_bias_x``, m/s^2), and a
    heading error scales with the change of speed (``sigma_heading``, rad; ``a_forward``,
    m/s^2)."""
    drift = math.hypot(gravity * sigma_roll, sigma_bias_x, a_forward * sigma_heading)
    return 3.0 * math.sqrt(2.0 * sigma_lateral**2 + (window_s * drift) ** 2)


def correlation_factor(residuals: np.ndarray, max_factor: float) -> float:
    """How many times the variance of one update's constraint error the filter must take
    when the errors of consecutive updates are correlated: ``(1 + rho) / (1 - rho)``, the
    variance of a mean of an AR(1) sequence over that of independent samples, with
    ``rho`` the lag-1 autocorrelation of ``residuals`` (about their mean, which a heading
    error offsets); 1 when ``rho <= 0``, at most ``max_factor``."""
    d = np.asarray(residuals, dtype=float)
    d = d - d.mean()
    power = float(d @ d)
    if d.size < 3 or not power > 0.0:
        return 1.0
    rho = float(d[1:] @ d[:-1]) / power
    if rho <= 0.0:
        return 1.0
    return min((1.0 + rho) / (1.0 - rho), max_factor) if rho < 1.0 else max_factor


class SlideMonitor:
    """A slide seen in the IMU: the SINS's sideways velocity (the constraint's lateral
    residual) changing faster than it can without one.

    A heading error only offsets that residual (by ``V dpsi``), a slide makes it grow:
    the rear axle of slip-side's first icy turn drifted to 1.29 m/s in 9 s, where on dry
    roads the residual moves by at most 0.05 m/s in any second (trajectories 1 and 2,
    with the filter's corrections). So the monitor sums the residual's change between
    updates from the integration alone (before each update, less the value the previous
    update left: the filter's own corrections do not count). A slide starts when that
    change over ``window_s`` exceeds :func:`slide_threshold` and ends when the residual
    has stopped changing for twice that (a fishtailing car's residual swings through
    zero) and is back at its level from before the slide, or the car drives straight (a
    car does not drift sideways on a straight: what is left is the filter's error, see
    the constraint's lock-out).
    """

    def __init__(self, window_s: float) -> None:
        self.window_s = float(window_s)
        self._changes: deque[tuple[float, float]] = deque()  # (t, integrated change)
        self._after: float | None = None  # the residual the latest update left
        self._before: float | None = None  # the residual before the slide, while sliding
        self._steady_since = math.inf  # since when the residual has stopped changing
        self.change = 0.0  # over the latest window, m/s

    @property
    def sliding(self) -> bool:
        return self._before is not None

    def observe(self, t: float, residual: float, threshold: float, straight: bool) -> bool:
        """The lateral residual before this update (m/s); True while sliding."""
        if self._after is not None:
            self._changes.append((t, residual - self._after))
        while self._changes and self._changes[0][0] <= t - self.window_s:
            self._changes.popleft()
        self.change = math.fsum(c for _, c in self._changes)
        self._after = residual
        if abs(self.change) > threshold:
            if self._before is None:
                self._before = residual - self.change
            self._steady_since = math.inf
            return True
        self._steady_since = min(self._steady_since, t)
        if (
            self._before is not None
            and t - self._steady_since >= 2.0 * self.window_s
            and (straight or abs(residual - self._before) <= threshold)
        ):
            self._before = None
        return self.sliding

    def corrected(self, residual: float) -> None:
        """The residual after this update's correction."""
        self._after = residual


class ConstraintGuard:
    """The constraint's slide monitor and lock-out recovery for one filter
    (:class:`~align.aligner_config.AlignerConfig`: ``slide_window_s``,
    ``nhc_lockout_s``). Appends what it does to ``events`` (t, text) and counts it in
    :attr:`counts`: slides, constraint updates left out in them, lock-outs recovered."""

    def __init__(self, cfg: AlignerConfig, events: list[tuple[float, str]]) -> None:
        self._deviation = ConstraintDeviation.from_config(cfg)
        n = cfg.nhc_correlation_updates
        self._residuals: deque[float] | None = deque(maxlen=n) if n >= 3 else None
        self._max_factor = cfg.nhc_correlation_max_factor
        window = cfg.slide_window_s
        self._slide = SlideMonitor(window) if window is not None else None
        self._lockout_s = cfg.nhc_lockout_s if cfg.gating else None
        self._events = events
        self._slide_start: float | None = None  # of the slide going on
        self._rejected_since = math.inf  # start of the rejections on a straight
        self.counts = {
            "slides": 0,
            "left_out_in_slides": 0,
            "lockouts": 0,
            "correlated_updates": 0,
        }

    def straight(self, p: LinearizationPoint) -> bool:
        """Whether the car drives straight: the turn's slip below the constraint's sigma."""
        return abs(self._deviation.slip_velocity(p)) < self._deviation.sigma_lateral

    def leave_out(
        self, p: LinearizationPoint, m: Measurement, x: np.ndarray, P: np.ndarray
    ) -> bool:
        """Whether the car slides at this update (the constraint then is left out)."""
        residual = float(m.z[0] - m.H[0] @ x)
        if self._residuals is not None:
            self._residuals.append(residual)
        slide = self._slide
        if slide is None:
            return False
        forward_n = p.C_b_n @ p.C_m_b[:, 1]
        threshold = slide_threshold(
            slide.window_s,
            self._deviation.sigmas(p)[0],
            math.sqrt(max(forward_n @ P[em.PHI, em.PHI] @ forward_n, 0.0)),
            math.sqrt(max(P[em.NABLA.start, em.NABLA.start], 0.0)),
            math.sqrt(max(P[em.PHI.start + 2, em.PHI.start + 2], 0.0)),
            p.a_forward,
        )
        t = p.t
        sliding = slide.observe(t, residual, threshold, self.straight(p))
        if sliding and self._slide_start is None:
            self._slide_start = t
            self.counts["slides"] += 1
            self._events.append(
                (
                    float(t),
                    f"slide: sideways velocity changed by {slide.change:+.3f} m/s in "
                    f"{slide.window_s:g} s (3 sigma {threshold:.3f}): constraint left out",
                )
            )
        elif not sliding and self._slide_start is not None:
            self._events.append(
                (float(t), f"slide over after {t - self._slide_start:.1f} s: constraint used again")
            )
            self._slide_start = None
        if sliding:
            self.counts["left_out_in_slides"] += 1
            self._rejected_since = math.inf  # a slide's rejections are no lock-out
        return sliding

    def correlated(self, p: LinearizationPoint, m: Measurement) -> Measurement:
        """The constraint with its lateral variance times :func:`correlation_factor` of
        its residuals over the last ``nhc_correlation_updates`` updates (left-out ones
        among them): where the car's departure from the constraint persists for several
        updates (the tyres in transient after a slide, 0.3-0.4 s on trajectory 3's
        recoveries), ten updates a second do not carry ten independent errors. Not on a
        straight (:meth:`straight`): there the tyres carry no side force, and residuals
        that drift together are the filter's own error being corrected, which a wider R
        would only keep (a sideways velocity error of 0.15 m/s then stayed at 0.12 m/s
        for 15 s, the lock-out never called)."""
        if self._residuals is None or len(self._residuals) < self._residuals.maxlen:
            return m
        if self.straight(p):
            return m
        f = correlation_factor(np.fromiter(self._residuals, float), self._max_factor)
        if f == 1.0:
            return m
        R = m.R.copy()
        R[0, 0] *= f
        self.counts["correlated_updates"] += 1
        return replace(m, R=R)

    def after_update(
        self,
        p: LinearizationPoint,
        m: Measurement,
        x: np.ndarray,
        P: np.ndarray,
        accepted: bool,
        work: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """After the constraint's gated update: once it has been rejected for
        ``nhc_lockout_s`` on a straight, widen the velocity covariance along what it sees
        (each innovation component to one sigma) and apply it. Returns (x, P)."""
        if self._locked_out(p, accepted):
            held = p.t - self._rejected_since
            nu = m.z - m.H @ x
            S = m.H @ P @ m.H.T + m.R
            P[em.DV, em.DV] += kalman.widening_for_innovation(nu, S, m.H[:, em.DV])
            x, P, _, _ = kalman.joseph_update(x, P, m.z, m.H, m.R, None, work)
            self.counts["lockouts"] += 1
            self._events.append(
                (
                    float(p.t),
                    f"constraint rejected for {held:.1f} s on a straight (innovation "
                    f"{np.array2string(nu, precision=3)} m/s): velocity sigma widened, "
                    "update applied",
                )
            )
            self._rejected_since = math.inf
        if self._slide is not None:
            self._slide.corrected(float(m.z[0] - m.H[0] @ x))  # the filter's corrections
        return x, P

    def _locked_out(self, p: LinearizationPoint, accepted: bool) -> bool:
        """Whether the constraint has now been rejected for ``nhc_lockout_s`` on a
        straight (a turn or an accepted update starts the count again)."""
        if self._lockout_s is None:
            return False
        if accepted or not self.straight(p):
            self._rejected_since = math.inf
            return False
        self._rejected_since = min(self._rejected_since, p.t)
        return p.t - self._rejected_since >= self._lockout_s
