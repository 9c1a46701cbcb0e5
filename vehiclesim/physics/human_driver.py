"""A person at the wheel: the ideal controller of :mod:`vehiclesim.physics.driver` seen
through human perception and action.

Structure (the classic driver-model decomposition: perception delay, a preview
controller, the arms' neuromuscular lag, motor noise; McRuer's crossover model puts the
effective delay of a person closing a tracking loop at 0.2-0.4 s):

- Perception: the controller is fed the car's planar state ``reaction_time_s`` late, the
  speed misjudged by a slowly varying error (first-order Gauss-Markov, ``speed_noise_mps``
  over ``speed_noise_correlation_s``: a glance at the speedometer now and then).
- Lane keeping: a person does not aim at the centre line but at a position that
  wanders within the lane (Gauss-Markov, ``wander_m`` over ``wander_correlation_s``,
  clipped to +/- ``lane_half_width_m``): the perceived position is shifted by it, so the
  controller brings the car to the wandering aim.
- Path control: the ideal controller's preview law with the person's look-ahead time
  ``preview_time_s`` (a nervous driver looks closer and corrects harder).
- Action: the steering command through the arms (first-order lag
  ``neuromuscular_lag_s``) plus motor noise on the road-wheel angle (Gauss-Markov,
  ``steer_noise_deg`` over ``steer_noise_correlation_s``); the throttle with pedal noise
  (``pedal_noise`` of full travel over ``pedal_noise_correlation_s``) and the speed loop's
  gain ``speed_gain``.

Scripted steer pulses still reach the wheels unfiltered; the scenario's gusts and the
wind (:mod:`vehiclesim.physics.wind`) come through :meth:`HumanDriver.chassis_force_w`.
Every random draw comes from the generator given (seeded by the scenario), in blocks.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from vehiclesim.physics.driver_laws import travel_angle
from vehiclesim.physics.vehicle import Commands
from vehiclesim.physics.wind import CrosswindTurbulence
from vehiclesim.scenario import DriverSettings
from vehiclesim.sensors.base import gauss_markov_step
from vehiclesim.truth.types import ChassisState

DEG = math.pi / 180.0


@dataclass(frozen=True)
class HumanParams:
    """A driver's traits (SI; angles rad of road-wheel angle)."""

    reaction_time_s: float
    neuromuscular_lag_s: float
    preview_time_s: float
    steer_noise_rad: float
    steer_noise_correlation_s: float
    wander_m: float
    wander_correlation_s: float
    lane_half_width_m: float
    speed_gain: float
    speed_noise_mps: float
    speed_noise_correlation_s: float
    pedal_noise: float
    pedal_noise_correlation_s: float


# A calm driver: a quarter second of delay, looks 1 s ahead, small wander (aimed
# position std 0.15 m), soft speed keeping. A nervous one: quicker but jerkier, looks
# 0.6 s ahead, four times the motor noise, wanders more, hunts on the throttle.
PRESETS: dict[str, HumanParams] = {
    "calm": HumanParams(
        reaction_time_s=0.25,
        neuromuscular_lag_s=0.12,
        preview_time_s=1.0,
        steer_noise_rad=0.03 * DEG,
        steer_noise_correlation_s=0.5,
        wander_m=0.15,
        wander_correlation_s=8.0,
        lane_half_width_m=0.6,
        speed_gain=0.6,
        speed_noise_mps=0.4,
        speed_noise_correlation_s=6.0,
        pedal_noise=0.01,
        pedal_noise_correlation_s=1.0,
    ),
    "nervous": HumanParams(
        reaction_time_s=0.2,
        neuromuscular_lag_s=0.08,
        preview_time_s=0.6,
        steer_noise_rad=0.12 * DEG,
        steer_noise_correlation_s=0.3,
        wander_m=0.25,
        wander_correlation_s=4.0,
        lane_half_width_m=0.8,
        speed_gain=1.5,
        speed_noise_mps=0.8,
        speed_noise_correlation_s=3.0,
        pedal_noise=0.04,
        pedal_noise_correlation_s=0.5,
    ),
}

_FIELD_MAP = {"steer_noise_deg": ("steer_noise_rad", DEG)}


def human_params(settings: DriverSettings) -> HumanParams:
    """The preset's traits with every field the scenario sets replacing the preset's."""
    base = PRESETS[settings.preset]
    changes = {}
    for f in type(settings).model_fields:
        if f in ("model", "preset", "seed"):
            continue
        value = getattr(settings, f)
        if value is None:
            continue
        name, scale = _FIELD_MAP.get(f, (f, 1.0))
        changes[name] = float(value) * scale
    return dataclasses.replace(base, **changes)


class _Markov:
    """A first-order Gauss-Markov process stepped at a fixed dt from a block of draws."""

    def __init__(self, sigma: float, tau: float, dt: float) -> None:
        self.sigma, self.tau, self.dt = sigma, tau, dt
        self.value = 0.0

    def start(self, n: float) -> None:
        self.value = self.sigma * n

    def step(self, n: float) -> float:
        if self.sigma > 0.0:
            self.value = gauss_markov_step(self.value, self.dt, self.sigma, self.tau, n)
        return self.value


class HumanDriver:
    """The driver interface of :class:`vehiclesim.physics.driver.Driver` (``commands``,
    ``chassis_force_w``, ``reset``, ``last``, ``state``) around an ideal one.

    ``inner``: the ideal Driver (its steering gains already carry the preview time);
    ``params``: the traits, None for none (then only the wind is added); ``wind``: a
    :class:`CrosswindTurbulence` or None; ``rng`` the driver's generator.
    """

    def __init__(
        self,
        inner: object,
        params: HumanParams | None,
        wind: CrosswindTurbulence | None,
        rng: np.random.Generator,
        dt: float,
    ) -> None:
        self.inner = inner
        self.params = params
        self.wind = wind
        self._rng = rng
        self.dt = dt
        self.reset()

    # -- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        self.inner.reset()  # type: ignore[attr-defined]
        if self.wind is not None:
            self.wind.reset()
        p = self.params
        self._draws = np.empty(0)
        self._k = 0
        self._cmd = Commands(0.0, 0.0, 0.0)
        if p is None:
            return
        dt = self.dt
        self._steer_noise = _Markov(p.steer_noise_rad, p.steer_noise_correlation_s, dt)
        self._wander = _Markov(p.wander_m, p.wander_correlation_s, dt)
        self._speed_err = _Markov(p.speed_noise_mps, p.speed_noise_correlation_s, dt)
        self._pedal = _Markov(p.pedal_noise, p.pedal_noise_correlation_s, dt)
        self._noises = (self._steer_noise, self._wander, self._speed_err, self._pedal)
        for m in self._noises:
            m.start(self._normal())
        n_delay = max(round(p.reaction_time_s / dt), 0)
        self._seen: deque[tuple[float, ...]] = deque(maxlen=n_delay + 1)
        self._arm = 0.0  # steering after the arms' lag, rad
        self._arm_started = False
        self.aim_m = 0.0
        self.steer_noise_rad = 0.0

    def _normal(self) -> float:
        if self._k >= self._draws.size:
            self._draws = self._rng.standard_normal(4096)
            self._k = 0
        n = float(self._draws[self._k])
        self._k += 1
        return n

    @property
    def last(self):  # type: ignore[no-untyped-def]
        """What the last step decided (the inner driver's record, with the person's
        steering and pedals)."""
        out = self.inner.last  # type: ignore[attr-defined]
        if self.params is None:
            return out
        return dataclasses.replace(
            out, steer_rad=self._cmd.steer, throttle=self._cmd.throttle, brake=self._cmd.brake
        )

    @property
    def state(self):  # type: ignore[no-untyped-def]
        return self.inner.state  # type: ignore[attr-defined]

    # -- one step ---------------------------------------------------------------------------

    def commands(self, t: float, chassis: ChassisState) -> Commands:
        p = self.params
        if p is None:
            return self.inner.commands(t, chassis)  # type: ignore[attr-defined]
        for m in self._noises:
            m.step(self._normal())
        C, v_w, w = chassis.C_m_w, chassis.v_w, chassis.omega_wm_m
        yaw = math.atan2(-C[0, 1], C[1, 1])
        v_fwd = float(v_w[0] * C[0, 1] + v_w[1] * C[1, 1] + v_w[2] * C[2, 1])
        yaw_rate = float(C[2, 0] * w[0] + C[2, 1] * w[1] + C[2, 2] * w[2])
        slip = float(max(chassis.wheels.slip_ratio[2], chassis.wheels.slip_ratio[3]))
        # aim: the wandering lane position; shifting the perceived position right by
        # it makes the controller steer the car to it (left of travel: -cos, -sin yaw)
        aim = min(max(self._wander.value, -p.lane_half_width_m), p.lane_half_width_m)
        self.aim_m = aim
        x = float(chassis.p_w[0]) + aim * math.cos(yaw)
        y = float(chassis.p_w[1]) + aim * math.sin(yaw)
        front = travel_angle(C, v_w, w, self.inner.steer_gains.wheelbase_m)  # type: ignore[attr-defined]
        rear = travel_angle(C, v_w, w, 0.0)
        self._seen.append((x, y, yaw, v_fwd + self._speed_err.value, yaw_rate, slip, front, rear))
        seen = self._seen[0]  # reaction_time_s ago (or the oldest kept, at the start)
        out = self.inner.step(t, *seen)  # type: ignore[attr-defined]
        # the arms' lag on the controller's steering; scripted pulses after it
        ctrl = out.steer_rad - out.steer_pulse_rad
        if not self._arm_started:
            self._arm, self._arm_started = ctrl, True
        elif p.neuromuscular_lag_s > 0.0:
            self._arm += (ctrl - self._arm) * min(self.dt / p.neuromuscular_lag_s, 1.0)
        else:
            self._arm = ctrl
        self.steer_noise_rad = self._steer_noise.value
        steer = self._arm + self.steer_noise_rad + out.steer_pulse_rad
        throttle, brake = out.throttle, out.brake
        if throttle > 0.0 and not out.overridden:
            throttle = min(max(throttle + self._pedal.value, 0.0), 1.0)
        self._cmd = Commands(throttle, brake, steer)
        return self._cmd

    def chassis_force_w(self, t: float, chassis: ChassisState) -> np.ndarray:
        """The scenario's gusts plus the wind's side force, world frame, N, (3,)."""
        f = self.inner.chassis_force_w(t, chassis)  # type: ignore[attr-defined]
        if self.wind is None:
            return f
        return f + self.wind.force_w(t, chassis)
