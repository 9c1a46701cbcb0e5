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

from align.units import G0

if TYPE_CHECKING:
    from align.aligner_config import AlignerConfig
    from align.linearization import LinearizationPoint


# The magic formula's shape factor of a car tyre's lateral force, Pacejka's typical 1.3
# (Tyre and Vehicle Dynamics, ch. 4; the project's car has 1.30): it sets how fast the slip
# angle outgrows the linear model as the force nears the friction limit.
LATERAL_SHAPE_FACTOR = 1.3


def tyre_slip_factor(
    a_lat: float, friction: float, shape: float = LATERAL_SHAPE_FACTOR, gravity: float = G0
) -> float:
    """How many times the slip angle of the linear tyre model the rear tyres need for the
    lateral acceleration ``a_lat`` (m/s^2) on a road of friction coefficient
    ``friction``: the magic formula ``u = sin(C atan(B alpha))`` (curvature 0) solved for
    the slip angle at the friction use ``u = |a_lat| / (friction g)``, over the linear
    ``u / (B C)``: ``C tan(asin(u) / C) / u``. 1 on a straight, 1.02 at u = 0.25 (a 100 m
    radius at 15 m/s on a dry road), 1.11 at u = 0.5, 1.24 at u = 0.68, 3.42 at the limit
    (u >= 1: the tyres slide, which the slide monitor takes over). 0 ``friction``: the
    linear tyre, 1."""
    if friction <= 0.0:
        return 1.0
    u = min(abs(a_lat) / (friction * gravity), 1.0)
    if u < 1e-4:  # the series: the closed form loses its digits near 0
        return 1.0 + u * u * (1.0 / 6.0 + 1.0 / (3.0 * shape * shape))
    return shape * math.tan(math.asin(u) / shape) / u


def constraint_sigmas(
    omega_z: float,
    a_forward: float,
    speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
    slip_gain: float,
    pitch_gain: float,
    friction: float = 0.0,
) -> tuple[float, float]:
    """How wrong the non-holonomic constraint is now: (lateral, vertical) sigma, m/s.

    Real tyres corner with a slip angle: the rear axle slides sideways by about
    ``slip_gain * a_lat * V`` with ``a_lat = omega_z V`` (``slip_gain``, s^2/m, is the rear
    slip angle per lateral acceleration; 0.0037 measured on the project's car, 0.62 deg
    at 0.3 g), times :func:`tyre_slip_factor` as the tyres near the road's ``friction``
    (0: the linear tyre). The body squats and dives on its suspension with the drive and
    brake force, so the velocity leaves the chassis plane by ``pitch_gain * a_forward *
    V`` (``a_forward``: specific force along the vehicle axis, m/s^2, i.e. acceleration
    plus the grade's share of gravity; ``pitch_gain``, s^2/m, the body pitch per unit of
    it). Each is added to the steady level ``sigma_lateral`` / ``sigma_vertical``.
    """
    turn = slip_gain * abs(omega_z) * speed * speed * tyre_slip_factor(omega_z * speed, friction)
    squat = pitch_gain * abs(a_forward) * abs(speed)
    return math.hypot(sigma_lateral, turn), math.hypot(sigma_vertical, squat)


def rear_slip_velocity(omega_z: float, speed: float, gain: float, friction: float) -> float:
    """The rear axle's sideways velocity in a turn, m/s along x_m (outwards: +x_m turning
    left, ``omega_z`` > 0, rad/s): ``gain omega_z V^2`` (``gain``: slip angle per lateral
    acceleration at small slip, s^2/m) times :func:`tyre_slip_factor`."""
    return gain * omega_z * speed * speed * tyre_slip_factor(omega_z * speed, friction)


@dataclass(frozen=True, slots=True)
class ConstraintDeviation:
    """How the car departs from the non-holonomic constraint at the rear axle.

    A known part: the body squats and dives on its suspension with the drive and brake
    force, pitching by ``squat_gain * a_forward`` (rad), so the rear axle moves along z_m
    at :meth:`squat_velocity` ``= -squat_gain * a_forward * V``; in a turn the rear axle
    slides outwards along x_m at :meth:`slip_velocity`, more than in proportion as the
    tyres near the road's ``friction`` (:func:`tyre_slip_factor`). The two models that rest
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
    friction: float = 0.0  # of the road the slip model assumes; 0: the linear tyre

    @classmethod
    def from_config(cls, cfg: AlignerConfig) -> ConstraintDeviation:
        return cls(
            cfg.nhc_lateral_sigma,
            cfg.nhc_vertical_sigma,
            cfg.nhc_slip_gain,
            cfg.nhc_pitch_gain,
            cfg.nhc_squat_gain,
            cfg.nhc_expected_slip_gain,
            cfg.nhc_road_friction,
        )

    def squat_velocity(self, p: LinearizationPoint) -> float:
        """Expected rear-axle velocity along z_m, m/s."""
        return -self.squat_gain * p.a_forward * p.speed

    def slip_velocity(self, p: LinearizationPoint) -> float:
        """Expected rear-axle velocity along x_m, m/s: in a turn the rear tyres run at a
        slip angle ``expected_slip_gain * a_lat`` times :func:`tyre_slip_factor` and the
        axle slides outwards (to the right, +x_m, in a left turn, omega_z > 0)."""
        return rear_slip_velocity(
            float(p.omega_nb_m[2]), p.speed, self.expected_slip_gain, self.friction
        )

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
            self.friction,
        )
