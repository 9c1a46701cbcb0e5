"""Analytic chassis-state sources without PyBullet, for fast sensor and filter tests.

A :class:`VehicleMotion` is given by smooth Euler-angle profiles of the vehicle frame m
(``C_m_w = Rz(yaw) Rx(pitch) Ry(roll)``, yaw counter-clockwise from north) and the
velocity of the m origin resolved in m (lateral x, forward y, vertical z). The angular
rate ``omega_wm_m`` is the exact derivative of the attitude; the world velocity is
``C_m_w v_m``; the world position is integrated (trapezoidal) by :meth:`states`.
Wheels roll at ``v_forward / r``; the driven rear wheels can be given a slip ratio
(spin > 0, lock = -1), and the car can be made airborne, to test what the radar and the
odometer see.

Factories: :func:`stationary`, :func:`straight`, :func:`circle`, :func:`slope`,
:func:`sinusoidal`, :func:`lateral_drift`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from align.units import DEG
from vehiclesim.physics.vehicle import VehicleParams
from vehiclesim.truth.types import ChassisState, WheelState

CAR_MASS_KG = 1500.0  # only for the nominal wheel loads

# shared read-only arrays (ChassisState is frozen; nobody writes into these)
_ZERO3 = np.zeros(3)
_ZERO4 = np.zeros(4)
_CONTACT = np.ones(4, dtype=bool)
_NO_CONTACT = np.zeros(4, dtype=bool)
for _a in (_ZERO3, _ZERO4, _CONTACT, _NO_CONTACT):
    _a.flags.writeable = False


@dataclass(frozen=True)
class Profile:
    """``c0 + c1 t + c2 t^2 / 2 + amp sin(2 pi freq_hz t + phase)`` and its derivative."""

    c0: float = 0.0
    c1: float = 0.0
    c2: float = 0.0
    amp: float = 0.0
    freq_hz: float = 0.0
    phase: float = 0.0

    def value(self, t: float) -> float:
        return (
            self.c0
            + self.c1 * t
            + 0.5 * self.c2 * t * t
            + self.amp * math.sin(2.0 * math.pi * self.freq_hz * t + self.phase)
        )

    def rate(self, t: float) -> float:
        w = 2.0 * math.pi * self.freq_hz
        return self.c1 + self.c2 * t + self.amp * w * math.cos(w * t + self.phase)


def _zero(_: float) -> float:
    return 0.0


def _false(_: float) -> bool:
    return False


@dataclass(frozen=True)
class VehicleMotion:
    """Analytic vehicle motion; angles in rad, speeds in m/s (see module docstring)."""

    yaw: Profile = field(default_factory=Profile)
    pitch: Profile = field(default_factory=Profile)
    roll: Profile = field(default_factory=Profile)
    forward: Profile = field(default_factory=Profile)
    lateral: Profile = field(default_factory=Profile)
    vertical: Profile = field(default_factory=Profile)
    rear_slip_ratio: Callable[[float], float] = _zero
    airborne: Callable[[float], bool] = _false
    wheel_radius_m: float = VehicleParams().wheel_radius

    def attitude(self, t: float) -> np.ndarray:
        """``C_m_w`` (3, 3) at t."""
        y, p, r = self.yaw.value(t), self.pitch.value(t), self.roll.value(t)
        cy, sy = math.cos(y), math.sin(y)
        cp, sp = math.cos(p), math.sin(p)
        cr, sr = math.cos(r), math.sin(r)
        # Rz(y) Rx(p) Ry(r), expanded
        return np.array(
            [
                [cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr],
                [sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr],
                [-cp * sr, sp, cp * cr],
            ]
        )

    def omega_m(self, t: float) -> np.ndarray:
        """``omega_wm_m`` (3,) rad/s: exact body rate of :meth:`attitude`."""
        p, r = self.pitch.value(t), self.roll.value(t)
        yd, pd, rd = self.yaw.rate(t), self.pitch.rate(t), self.roll.rate(t)
        cp, sp = math.cos(p), math.sin(p)
        cr, sr = math.cos(r), math.sin(r)
        return np.array([cr * pd - sr * cp * yd, sp * yd + rd, sr * pd + cr * cp * yd])

    def state(self, t: float, p_w: np.ndarray | None = None) -> ChassisState:
        C = self.attitude(t)
        vx, vy, vz = self.lateral.value(t), self.forward.value(t), self.vertical.value(t)
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = C.tolist()
        v_w = np.array(
            (
                c00 * vx + c01 * vy + c02 * vz,
                c10 * vx + c11 * vy + c12 * vz,
                c20 * vx + c21 * vy + c22 * vz,
            )
        )
        slip = self.rear_slip_ratio(t)
        w_roll = vy / self.wheel_radius_m
        w_rear = w_roll * (1.0 + slip)
        air = self.airborne(t)
        load = 0.0 if air else CAR_MASS_KG * 9.81 / 4.0
        return ChassisState(
            t=t,
            p_w=_ZERO3 if p_w is None else p_w,
            v_w=v_w,
            C_m_w=C,
            omega_wm_m=self.omega_m(t),
            wheels=WheelState(
                omega=np.array((w_roll, w_roll, w_rear, w_rear)),
                load=np.array((load, load, load, load)),
                in_contact=_NO_CONTACT if air else _CONTACT,
                slip_ratio=np.array((0.0, 0.0, slip, slip)),
                slip_angle=_ZERO4,
                steer=_ZERO4,
            ),
        )

    def states(self, duration_s: float, rate_hz: int) -> Iterator[ChassisState]:
        """States at t = k / rate_hz, k = 0 .. duration * rate (inclusive), with the
        world position integrated trapezoidally from the velocity."""
        n = round(duration_s * rate_hz)
        dt = 1.0 / rate_hz
        p = np.zeros(3)
        v_prev = None
        for k in range(n + 1):
            s = self.state(k / rate_hz, p)
            if v_prev is not None:
                p = p + 0.5 * dt * (v_prev + s.v_w)
                s = ChassisState(s.t, p, s.v_w, s.C_m_w, s.omega_wm_m, s.wheels)
            v_prev = s.v_w
            yield s


def stationary(
    yaw_deg: float = 30.0, pitch_deg: float = 0.0, roll_deg: float = 0.0
) -> VehicleMotion:
    """At rest with a fixed attitude."""
    return VehicleMotion(
        yaw=Profile(yaw_deg * DEG), pitch=Profile(pitch_deg * DEG), roll=Profile(roll_deg * DEG)
    )


def straight(
    speed_mps: float = 15.0, accel_mps2: float = 0.0, yaw_deg: float = 0.0, **kw: object
) -> VehicleMotion:
    """Straight and level, speed ``speed + accel t``."""
    return VehicleMotion(yaw=Profile(yaw_deg * DEG), forward=Profile(speed_mps, accel_mps2), **kw)  # type: ignore[arg-type]


def circle(
    speed_mps: float = 10.0, yaw_rate_deg_s: float = 6.0, yaw_deg: float = 0.0, **kw: object
) -> VehicleMotion:
    """Level constant-rate turn (+ left) at constant speed."""
    return VehicleMotion(
        yaw=Profile(yaw_deg * DEG, yaw_rate_deg_s * DEG), forward=Profile(speed_mps), **kw
    )  # type: ignore[arg-type]


def slope(
    grade_percent: float = 5.0,
    speed_mps: float = 10.0,
    accel_mps2: float = 0.0,
    yaw_deg: float = 0.0,
) -> VehicleMotion:
    """Straight up (grade > 0) or down a constant grade, nose pitched by the grade."""
    return VehicleMotion(
        yaw=Profile(yaw_deg * DEG),
        pitch=Profile(math.atan(grade_percent / 100.0)),
        forward=Profile(speed_mps, accel_mps2),
    )


def sinusoidal(
    speed_mps: float = 12.0,
    yaw_rate_deg_s: float = 1.0,
    yaw_amp_deg: float = 10.0,
    pitch_amp_deg: float = 3.0,
    roll_amp_deg: float = 2.0,
    speed_amp_mps: float = 3.0,
    period_s: float = 20.0,
) -> VehicleMotion:
    """Weaving, pitching, rolling, speeding up and slowing down at incommensurate
    frequencies around a slow turn: rates and accelerations on every axis (coning and
    sculling) and a changing slope."""
    f = 1.0 / period_s
    return VehicleMotion(
        yaw=Profile(0.3, yaw_rate_deg_s * DEG, amp=yaw_amp_deg * DEG, freq_hz=f),
        pitch=Profile(0.01, amp=pitch_amp_deg * DEG, freq_hz=f * 1.618, phase=0.4),
        roll=Profile(-0.005, amp=roll_amp_deg * DEG, freq_hz=f * 2.414, phase=1.1),
        forward=Profile(speed_mps, amp=speed_amp_mps, freq_hz=f * 0.73, phase=0.2),
        vertical=Profile(amp=0.05, freq_hz=f * 3.3),
    )


def lateral_drift(speed_mps: float = 2.0, yaw_deg: float = 0.0) -> VehicleMotion:
    """Sliding purely sideways (+ to the right), nose fixed: zero forward speed."""
    return VehicleMotion(yaw=Profile(yaw_deg * DEG), lateral=Profile(speed_mps))
