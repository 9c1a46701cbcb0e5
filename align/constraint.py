"""How the car departs from the non-holonomic constraint at the rear axle.

The constraint says the rear axle moves along the vehicle's forward axis y_m. A real car
breaks it in two ways the models of :mod:`align.measurements` need: a known part that is
subtracted from the measurement (the rear tyres' slip in turns along x_m, the body's
squat on its suspension along z_m) and an uncertain part that sets R (a steady level,
the spread of the slip about its model, the unmodelled pitch). Velocities in m/s in the
vehicle frame m (x right, y forward, z up); gains as in :class:`align.aligner_config.AlignerConfig`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from align.aligner_config import AlignerConfig
    from align.linearization import LinearizationPoint


def constraint_sigmas(
    omega_z: float,
    a_forward: float,
    speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
    slip_gain: float,
    pitch_gain: float,
) -> tuple[float, float]:
    """How wrong the non-holonomic constraint is now: (lateral, vertical) sigma, m/s.

    Real tyres corner with a slip angle: the rear axle slides sideways by about
    ``slip_gain * a_lat * V`` with ``a_lat = omega_z V`` (``slip_gain``, s^2/m, is the rear
    slip angle per lateral acceleration; 0.0037 measured on the project's car, 0.62 deg
    at 0.3 g). The body squats and dives on its suspension with the drive and brake
    force, so the velocity leaves the chassis plane by ``pitch_gain * a_forward * V``
    (``a_forward``: specific force along the vehicle axis, m/s^2, i.e. acceleration plus
    the grade's share of gravity; ``pitch_gain``, s^2/m, the body pitch per unit of it).
    Each is added to the steady level ``sigma_lateral`` / ``sigma_vertical``.
    """
    turn = slip_gain * abs(omega_z) * speed * speed
    squat = pitch_gain * abs(a_forward) * abs(speed)
    return math.hypot(sigma_lateral, turn), math.hypot(sigma_vertical, squat)


@dataclass(frozen=True, slots=True)
class ConstraintDeviation:
    """How the car departs from the non-holonomic constraint at the rear axle.

    A known part: the body squats and dives on its suspension with the drive and brake
    force, pitching by ``squat_gain * a_forward`` (rad), so the rear axle moves along z_m
    at :meth:`squat_velocity` ``= -squat_gain * a_forward * V``; in a turn the rear axle
    slides outwards along x_m at :meth:`slip_velocity`. The two models that rest
    on the constraint (the explicit constraint and the DR velocity, which assumes motion
    along y_m) subtract it from z; H holds it constant (its own state dependence, through
    alpha and dK, is of order ``squat_gain |f| |alpha| V``). An uncertain part, R: the
    steady levels ``sigma_lateral``, ``sigma_vertical`` plus the slip in turns and the
    unmodelled pitch, see :func:`constraint_sigmas` (``slip_gain``, ``pitch_gain``).
    """

    sigma_lateral: float
    sigma_vertical: float
    slip_gain: float
    pitch_gain: float
    squat_gain: float
    expected_slip_gain: float = 0.0

    @classmethod
    def from_config(cls, cfg: AlignerConfig) -> ConstraintDeviation:
        return cls(
            cfg.nhc_lateral_sigma,
            cfg.nhc_vertical_sigma,
            cfg.nhc_slip_gain,
            cfg.nhc_pitch_gain,
            cfg.nhc_squat_gain,
            cfg.nhc_expected_slip_gain,
        )

    def squat_velocity(self, p: LinearizationPoint) -> float:
        """Expected rear-axle velocity along z_m, m/s."""
        return -self.squat_gain * p.a_forward * p.speed

    def slip_velocity(self, p: LinearizationPoint) -> float:
        """Expected rear-axle velocity along x_m, m/s: in a turn the rear tyres run at a
        slip angle ``expected_slip_gain * a_lat`` and the axle slides outwards (to the
        right, +x_m, in a left turn, omega_z > 0): ``expected_slip_gain omega_z V^2``."""
        return self.expected_slip_gain * float(p.omega_nb_m[2]) * p.speed * p.speed

    def expected_m(self, p: LinearizationPoint) -> np.ndarray:
        """The known deviation as a rear-axle velocity in m (3,), m/s."""
        return np.array([self.slip_velocity(p), 0.0, self.squat_velocity(p)])

    def sigmas(self, p: LinearizationPoint) -> tuple[float, float]:
        """(lateral, vertical) sigma of the constraint now, m/s."""
        return constraint_sigmas(
            float(p.omega_nb_m[2]),
            p.a_forward,
            p.speed,
            self.sigma_lateral,
            self.sigma_vertical,
            self.slip_gain,
            self.pitch_gain,
        )


def slide_threshold(
    window_s: float,
    sigma_lateral: float,
    sigma_roll: float,
    sigma_bias_x: float,
    sigma_heading: float,
    a_forward: float,
    gravity: float = 9.8,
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
