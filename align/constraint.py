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
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from align.aligner_config import AlignerConfig
    from align.linearization import LinearizationPoint


def constraint_sigmas(
    a_lateral: float,
    a_forward: float,
    speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
    slip_gain: float,
    pitch_gain: float,
    slide: float = 0.0,
) -> tuple[float, float]:
    """How wrong the non-holonomic constraint is now: (lateral, vertical) sigma, m/s.

    Real tyres corner with a slip angle: the rear axle slides sideways by about
    ``slip_gain * |a_lateral| * V`` (``a_lateral``: the specific force along x_m, what
    the tyres' side force gives the car, m/s^2; ``slip_gain``, s^2/m, the rear slip angle
    per unit of it). The body squats and dives on its suspension with the drive and brake
    force, so the velocity leaves the chassis plane by ``pitch_gain * a_forward * V``
    (``a_forward``: specific force along the vehicle axis, m/s^2, i.e. acceleration plus
    the grade's share of gravity; ``pitch_gain``, s^2/m, the body pitch per unit of it).
    Each is added to the steady level ``sigma_lateral`` / ``sigma_vertical``.

    ``slide`` (m/s): the sideways velocity the rolling tyres do not explain, beyond what
    the filter's own uncertainty could make of it (:class:`SlideMonitor`). While there is
    any, the car slides: the lateral row carries no information and is left out
    (:data:`SLIDING_LATERAL_SIGMA`). A slide's error lasts for a hundred updates, so a
    sigma widened to its size still lets them add up (slip-side, seed 101: the heading 5
    sigma out with it widened; within 2 sigma with the row left out; left out only once
    past the lateral sigma, east 6 sigma out after the first icy turn).
    """
    turn = slip_gain * abs(a_lateral) * abs(speed)
    squat = pitch_gain * abs(a_forward) * abs(speed)
    lateral = SLIDING_LATERAL_SIGMA if slide > 0.0 else math.hypot(sigma_lateral, turn)
    return lateral, math.hypot(sigma_vertical, squat)


SLIDING_LATERAL_SIGMA = 1e3  # m/s: the lateral row left out (1e-9 of a normal weight)


def unexplained_lateral_acceleration(
    f_lateral: float, g_lateral: float, omega_z: float, speed: float
) -> float:
    """The rate of the sideways velocity along x_m, m/s^2: specific force plus gravity
    along x_m less the turn's centripetal part, ``f_x + g_x + omega_z V`` (v_m' = f_m +
    g_m - omega x v_m with v_m = (0, V, 0)). Zero for a car that rolls along its axis
    however it turns: in a left turn (omega_z > 0) the tyres push it left, f_x = -omega_z
    V; in a slide the body yaws faster than the tyres' side force, bounded by mu g,
    turns its velocity."""
    return f_lateral + g_lateral + omega_z * speed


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
        """Expected rear-axle velocity along x_m, m/s: the rear tyres carry the side force
        at a slip angle ``expected_slip_gain * |a_lateral|`` and the axle slides against
        it (outwards, +x_m, in a left turn, where the force and a_lateral point left):
        ``-expected_slip_gain a_lateral V``. The measured force, not ``omega_z V``: in a
        steady turn the two agree, but a sliding car yaws faster than its tyres push."""
        return -self.expected_slip_gain * p.a_lateral * p.speed

    def expected_m(self, p: LinearizationPoint) -> np.ndarray:
        """The known deviation as a rear-axle velocity in m (3,), m/s."""
        return np.array([self.slip_velocity(p), 0.0, self.squat_velocity(p)])

    def sigmas(self, p: LinearizationPoint) -> tuple[float, float]:
        """(lateral, vertical) sigma of the constraint now, m/s."""
        return constraint_sigmas(
            p.a_lateral,
            p.a_forward,
            p.speed,
            self.sigma_lateral,
            self.sigma_vertical,
            self.slip_gain,
            self.pitch_gain,
            p.slide,
        )


SLIDE_MIN_SPEED = 1.0  # m/s


@dataclass
class SlideMonitor:
    """The rear axle's sideways velocity that the tyres' rolling does not explain, from
    the IMU alone, per filter update: the :func:`unexplained_lateral_acceleration` at the
    IMU point integrated over the update interval (the interval's mean specific force
    against the mean of the yaw rate and speed at its ends: the rate at the end alone
    would count a 2 s turn-in at 15 m/s as 0.1 m/s of slide), moved to the rear axle (less
    the change of ``(omega x r_imu)_x``) and less the change of the expected turn slip,
    with a leak of time constant ``tau_s``. A car that rolls keeps it near zero; in a slide it
    follows the sideways velocity the slide builds up and, after it, the velocity's
    return, for about ``tau_s``. The leak bounds what an attitude error feeds it: g times
    the error times ``tau_s``, 5.7 mm/s per arcmin of roll at 2 s. Below
    :data:`SLIDE_MIN_SPEED` it is held at zero: a car at rest or crawling does not slide,
    and the coarse attitude's error (up to a degree before the level converges, at rest)
    would otherwise read as one."""

    tau_s: float
    slide: float = 0.0  # m/s
    _lever_x: float | None = None  # (omega_nb_m x r_imu_m)_x at the previous update
    _omega_z: float = 0.0  # rad/s, yaw rate at the previous update
    _speed: float = 0.0  # m/s, speed at the previous update
    _slip: float = 0.0  # the expected slip velocity at the previous update

    def step(
        self,
        T: float,
        f_lateral: float,
        g_lateral: float,
        omega_nb_m: np.ndarray,
        speed: float,
        r_imu_m: np.ndarray,
        expected_slip_gain: float,
        accel_error_sigma: float = 0.0,
    ) -> tuple[float, float]:
        """One update interval of ``T`` s: (a_lateral at the rear axle, m/s^2, the
        interval's mean; the slide, m/s). ``f_lateral``, ``g_lateral``: the interval's
        mean specific force and gravity along x_m at the IMU point; ``omega_nb_m``: the
        body rate now; ``speed``: along y_m; ``accel_error_sigma``: the filter's own
        sigma of the unexplained acceleration (gravity through its tilt sigma, the
        lateral accelerometer bias), m/s^2. The slide is what the integral holds beyond
        three times what that error makes of it (``3 sigma tau_s``): a sideways velocity
        the IMU shows, not one the filter's uncertainty could have made up."""
        w = omega_nb_m
        lever_x = float(w[1] * r_imu_m[2] - w[2] * r_imu_m[1])
        first = self._lever_x is None
        if first:
            self._omega_z, self._speed = float(w[2]), speed
        d_lever = 0.0 if first else lever_x - self._lever_x  # type: ignore[operator]
        # the rear axle's acceleration: the IMU point's less d/dt (omega x r)
        a_lateral = f_lateral - (d_lever / T if T > 0.0 else 0.0)
        slip = -expected_slip_gain * a_lateral * speed
        mean_omega_z = 0.5 * (self._omega_z + float(w[2]))
        mean_speed = 0.5 * (self._speed + speed)
        du = unexplained_lateral_acceleration(f_lateral, g_lateral, mean_omega_z, mean_speed) * T
        du -= d_lever + (slip - self._slip)
        self._lever_x, self._omega_z, self._speed, self._slip = lever_x, float(w[2]), speed, slip
        if abs(speed) < SLIDE_MIN_SPEED:
            self.slide = 0.0
        else:
            self.slide = self.slide * math.exp(-T / self.tau_s) + du
        return a_lateral, max(0.0, abs(self.slide) - 3.0 * accel_error_sigma * self.tau_s)
