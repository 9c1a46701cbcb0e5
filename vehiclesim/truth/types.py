"""What the physics world reports after each step, in the world frame w (= local ENU).

``world.py`` fills these from PyBullet; ``truth.py`` turns a stream of them into the
geodetic truth record; the sensors read that record. Nothing here knows PyBullet.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

WHEEL_NAMES = ("fl", "fr", "rl", "rr")


class WheelState(NamedTuple):
    """Per-wheel values, each an ndarray of shape (4,) in the order of WHEEL_NAMES.
    Immutable; a named tuple, like :class:`ChassisState`: built at every physics step,
    where a frozen dataclass costs twice as much (1.6 against 0.8 us)."""

    omega: np.ndarray  # spin rate about the axle, rad/s (+ rolling forward)
    load: np.ndarray  # normal force from the ground, N
    in_contact: np.ndarray  # bool
    slip_ratio: np.ndarray  # (omega r - v_x) / max(|v_x|, eps), dimensionless
    slip_angle: np.ndarray  # rad, + when the contact patch slides to the left
    steer: np.ndarray  # road-wheel steering angle, rad (+ left)


class ChassisState(NamedTuple):
    """Chassis state at time t (s, t = 0 after settling), m-frame origin (rear axle centre).
    Immutable (a named tuple: see :class:`WheelState`).

    p_w        : ndarray (3,), m, position in the flat world
    v_w        : ndarray (3,), m/s, velocity of the m origin, world (= ENU)
    C_m_w      : ndarray (3, 3), vehicle frame to world (= C_m_n, see DESIGN.md section 3)
    omega_wm_m : ndarray (3,), rad/s, chassis angular rate against the world, in m
    """

    t: float
    p_w: np.ndarray
    v_w: np.ndarray
    C_m_w: np.ndarray
    omega_wm_m: np.ndarray
    wheels: WheelState


@dataclass(frozen=True, slots=True)
class ChassisBlock:
    """Consecutive chassis states as arrays, one row per state (the fields of
    :class:`ChassisState` stacked): ``t`` (n,), ``p_w``, ``v_w``, ``omega_wm_m`` (n, 3),
    ``C_m_w`` (n, 3, 3), ``wheels`` a :class:`WheelState` of (n, 4) arrays."""

    t: np.ndarray
    p_w: np.ndarray
    v_w: np.ndarray
    C_m_w: np.ndarray
    omega_wm_m: np.ndarray
    wheels: WheelState
