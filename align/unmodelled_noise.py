"""What the error model does not hold, added to the covariance P (26, 26) in place.

Three effects grow the uncertainty of states whose error dynamics (:mod:`align.error_model`)
leave them out: an IMU gap bridged with held rates, the turn of the DR's frame by the part
of its velocity error that is no state, and the position of a DR coasting on the SINS
speed through an aiding dropout. Each is a small pure function of P and the values it
needs; :class:`~align.aligner.Aligner` calls them. State layout and sign conventions:
:mod:`align.error_model`; angles rad, velocities m/s, lat rad, h m, times s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from align import error_model as em
from align.earth import radii
from align.units import G0


def add_imu_gap(
    P: np.ndarray, gap: float, angular_accel: float, jerk: float, lat: float, h: float
) -> None:
    """An IMU gap of ``gap`` s bridged with held rates: the unknown change of the body
    rate (``angular_accel``, rad/s^2) and of the specific force (``jerk``, m/s^3) over
    it, as errors of the SINS and (same gyros, fully correlated) DR attitude, the SINS
    velocity and position (velocity and position correlated, per axis), at the SINS's
    ``lat``, ``h``."""
    a, j = angular_accel, jerk
    s_phi = 0.5 * a * gap**2
    s_v = 0.5 * j * gap**2 + G0 * a * gap**3 / 6.0
    s_p = j * gap**3 / 6.0 + G0 * a * gap**4 / 24.0
    R_M, R_N = radii(lat)
    # ENU velocity axis -> position state (lat, lon, h) and its metres per unit
    to_pos = (
        (em.DPOS.start + 1, (R_N + h) * math.cos(lat)),
        (em.DPOS.start, R_M + h),
        (em.DPOS.start + 2, 1.0),
    )
    for i in range(3):
        p, d = em.PHI.start + i, em.PHI_D.start + i
        P[p, p] += s_phi**2
        P[d, d] += s_phi**2
        P[p, d] += s_phi**2
        P[d, p] += s_phi**2
        v = em.DV.start + i
        r, metres = to_pos[i]
        P[v, v] += s_v**2
        P[r, r] += (s_p / metres) ** 2
        P[v, r] += s_v * s_p / metres
        P[r, v] += s_v * s_p / metres


def add_dr_turn(P: np.ndarray, bounds: Sequence[float], turn_sum: list[float]) -> None:
    """phi_D's variance grown by the turn of the DR's frame that its error model does not
    hold: ``bounds`` (3,) rad per ENU axis over the interval, ``turn_sum`` the running sum
    of the earlier bounds (updated in place).

    The DR turns its navigation frame with the transport rate of its own velocity. The
    error model carries the part of that velocity's error that is a state (phi_D, alpha,
    dK), not the rest: the constraint broken in a slide or a spin (metres per second
    across the car for seconds), wheel slip under the odometer, the speed's noise. Over
    the interval that rest turns phi_D by at most
    :func:`~align.dead_reckoning.transport_turn_bound` of the SINS-minus-DR velocity (the
    SINS is right to centimetres per second, so the difference is the DR's error). It is
    coherent through a slide, so each axis's added variance is kept at the square of the
    running sum of the bounds (``d^2 + 2 d S``), not a sum of squares. Without it each
    spin on ice left a step of about 0.5" in the 2" attitude difference that no state
    could take, and 6000 updates of that step moved installation z by 2' at a sigma of
    0.6' (docs/model.md)."""
    for k, d in enumerate(bounds):
        P[em.PHI_D.start + k, em.PHI_D.start + k] += d * (d + 2.0 * turn_sum[k])
        turn_sum[k] += d


def add_dr_coasting(P: np.ndarray, T: float, lat: float, h: float) -> None:
    """The DR coasting on the SINS speed carries the SINS's velocity error over ``T`` s
    (not in its error model): its position sigma grows by the SINS velocity sigma times
    T, per axis, at ``lat``, ``h``."""
    R_M, R_N = radii(lat)
    sE, sN, sU = (math.sqrt(max(P[i, i], 0.0)) * T for i in range(em.DV.start, em.DV.stop))
    for i, d in (
        (em.DPOS_D.start, sN / (R_M + h)),
        (em.DPOS_D.start + 1, sE / ((R_N + h) * math.cos(lat))),
        (em.DPOS_D.start + 2, sU),
    ):
        P[i, i] = (math.sqrt(max(P[i, i], 0.0)) + d) ** 2
