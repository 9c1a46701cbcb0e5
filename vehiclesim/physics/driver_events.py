"""The scenario's scheduled driver events (``scenario.events``) as time tables.

``throttle`` / ``brake`` replace the driver's pedals with the given fraction for the
event's duration (the brake wins where both are active); ``steer`` adds a road-wheel
angle pulse (deg in the scenario, rad here, + left) and ``gust`` a lateral force on the
chassis (N, + to the right of the car), both with raised-cosine edges. The kernels
(:func:`pedal_override_at`, :func:`pulse_sum`) are compiled by :func:`compiled.jit`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from compiled import jit
from vehiclesim.scenario import DriverEvent


@jit
def pulse_shape(t, t0, duration, edge_s):  # type: ignore[no-untyped-def]
    """Smooth pulse in [0, 1]: 0 outside [t0, t0 + duration], raised-cosine ramps of
    ``edge_s`` (clipped to half the duration) at both ends, 1 between."""
    u = t - t0
    if u <= 0.0 or u >= duration:
        return 0.0
    edge = min(edge_s, 0.5 * duration)
    if edge <= 0.0:
        return 1.0
    d = min(u, duration - u)
    if d >= edge:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * d / edge)


EVENT_DTYPE = np.dtype(
    [("t0", np.float64), ("duration", np.float64), ("magnitude", np.float64)]
)  # a row of EventSchedule.tables


@dataclass(frozen=True, slots=True)
class EventSchedule:
    """The scenario's events split by kind, as (t0, duration, magnitude) float tuples
    sorted by start (steer magnitudes converted to rad). ``tables``: the same four kinds
    as read-only structured arrays (dtype :data:`EVENT_DTYPE`) for the kernels, in the
    order (throttle, brake, steer, gust)."""

    throttle: tuple[tuple[float, float, float], ...] = ()
    brake: tuple[tuple[float, float, float], ...] = ()
    steer: tuple[tuple[float, float, float], ...] = ()
    gust: tuple[tuple[float, float, float], ...] = ()
    edge_s: float = 0.3  # raised-cosine edge of steer pulses and gusts
    tables: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        tabs = []
        for rows in (self.throttle, self.brake, self.steer, self.gust):
            tab = np.array([tuple(r) for r in rows], dtype=EVENT_DTYPE)
            tab.flags.writeable = False
            tabs.append(tab)
        object.__setattr__(self, "tables", tuple(tabs))

    @classmethod
    def from_events(cls, events: Sequence[DriverEvent], edge_s: float = 0.3) -> EventSchedule:
        def pick(kind: str, scale: float = 1.0) -> tuple[tuple[float, float, float], ...]:
            rows = [(e.t_s, e.duration_s, e.magnitude * scale) for e in events if e.kind == kind]
            return tuple(sorted(rows))

        return cls(
            pick("throttle"), pick("brake"), pick("steer", math.pi / 180.0), pick("gust"), edge_s
        )


@jit
def pedal_override_at(throttles, brakes, t):  # type: ignore[no-untyped-def]
    """(forced, throttle, brake) from the throttle and brake event tables at time t:
    the first brake event active at t wins, else the first throttle event."""
    for j in range(brakes.shape[0]):
        e = brakes[j]
        if e["t0"] <= t < e["t0"] + e["duration"]:
            return True, 0.0, e["magnitude"]
    for j in range(throttles.shape[0]):
        e = throttles[j]
        if e["t0"] <= t < e["t0"] + e["duration"]:
            return True, e["magnitude"], 0.0
    return False, 0.0, 0.0


def pedal_override(schedule: EventSchedule, t: float) -> tuple[float, float] | None:
    """(throttle, brake) forced by a throttle or brake event active at t, else None.
    When both kinds overlap, the brake wins (and the throttle is released)."""
    thr, brk, _, _ = schedule.tables
    forced, throttle, brake = pedal_override_at(thr, brk, float(t))
    return (throttle, brake) if forced else None


@jit
def pulse_sum(events, t, edge_s):  # type: ignore[no-untyped-def]
    """Sum of the smooth pulses of an event table (one kind) at time t."""
    total = 0.0
    for j in range(events.shape[0]):
        e = events[j]
        t0, dur = e["t0"], e["duration"]
        if t0 < t < t0 + dur:
            total += e["magnitude"] * pulse_shape(t, t0, dur, edge_s)
    return total


def steer_pulse(schedule: EventSchedule, t: float) -> float:
    """Road-wheel angle added by steer events at t, rad (+ left)."""
    return pulse_sum(schedule.tables[2], float(t), schedule.edge_s)


def gust_force(schedule: EventSchedule, t: float) -> float:
    """Lateral gust force at t, N (+ to the right of the car)."""
    return pulse_sum(schedule.tables[3], float(t), schedule.edge_s)
