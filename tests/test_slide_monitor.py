"""The slide monitor sees sideways velocity the rolling tyres do not explain, and only that:
a body that rolls along its axis through a turn (entry, steady, exit, with the expected
rear slip) keeps it near zero; a body whose velocity turns away from its axis shows that
velocity; an attitude error feeds it no more than g times the error times the leak."""

from __future__ import annotations

import math

import numpy as np
import pytest

from align.constraint import SlideMonitor, unexplained_lateral_acceleration

T = 0.1  # s, the filter's update interval
R_IMU = np.array([0.0, 1.35, 0.3])  # m, IMU ahead of and above the rear axle
V = 15.0  # m/s


def _yaw_rate(t: float) -> float:
    """A left turn: 2 s entry, 4 s at 0.2 rad/s (0.3 g at 15 m/s), 2 s exit."""
    ramp = min(max(t - 1.0, 0.0) / 2.0, 1.0) - min(max(t - 7.0, 0.0) / 2.0, 1.0)
    return 0.2 * ramp


def _run(monitor: SlideMonitor, gain: float, v_side: callable, end_s: float = 10.0) -> list[float]:  # type: ignore[valid-type]
    """Feed the monitor the IMU-point specific force of a body with rear-axle sideways
    velocity ``v_side(t)`` (plus the expected slip of ``gain``) and yaw rate ``_yaw_rate``,
    at constant forward speed; returns |slide| per update."""
    out = []
    slip0 = 0.0
    for k in range(1, int(end_s / T) + 1):
        t0, t1 = (k - 1) * T, k * T
        w0, w1 = _yaw_rate(t0), _yaw_rate(t1)
        # the rear axle: a_x = d(v_x)/dt - omega_z V, where v_x holds the expected slip
        # -gain a_x V, which the side force a_x itself makes (solved for this interval)
        a_rolling = -0.5 * (w0 + w1) * V + (v_side(t1) - v_side(t0)) / T
        kv = gain * V
        slip1 = (-kv * a_rolling + kv * slip0 / T) / (1.0 + kv / T)
        a_rear = a_rolling + (slip1 - slip0) / T
        slip0 = slip1
        # at the IMU point: plus d/dt (omega x r)_x = -omega_z' r_y
        f_imu = a_rear - (w1 - w0) / T * R_IMU[1]
        _, slide = monitor.step(T, f_imu, 0.0, np.array([0.0, 0.0, w1]), V, R_IMU, gain)
        out.append(slide)
    return out


@pytest.mark.parametrize("gain", [0.0, 0.0035])
def test_a_rolling_car_shows_no_slide_through_a_turn(gain: float) -> None:
    slides = _run(SlideMonitor(2.0), gain, lambda t: 0.0)
    assert max(slides) < 0.02 * 0.05  # against the constraint's steady 0.02 m/s


def test_a_slide_shows_the_sideways_velocity_it_builds() -> None:
    """In the steady part of the turn the rear swings out at 0.8 m/s/s for 1 s: the
    monitor follows the leaky integral of that velocity's rate."""

    def v_side(t: float) -> float:
        return 0.8 * min(max(t - 4.0, 0.0), 1.0)

    tau = 2.0
    slides = _run(SlideMonitor(tau), 0.0035, v_side, end_s=8.0)
    peak = max(slides)
    expected = 0.8 * tau * (1.0 - math.exp(-1.0 / tau))  # at the end of the 1 s build-up
    assert peak == pytest.approx(expected, rel=0.05)
    assert slides[int(5.0 / T) - 1] == pytest.approx(expected, rel=0.05)
    # it fades with the leak after the slide (the velocity stays, the rate is gone)
    assert slides[-1] == pytest.approx(expected * math.exp(-3.0 / tau), rel=0.05)


def test_an_attitude_error_feeds_the_monitor_at_most_g_error_tau_and_rest_nothing() -> None:
    roll_error = 1.0 / 60.0 * math.pi / 180.0  # 1 arcmin: gravity leaks into x_m
    tau = 2.0
    monitor = SlideMonitor(tau)
    for _ in range(600):
        g_lateral = 9.8 * roll_error
        _, slide = monitor.step(T, 0.0, g_lateral, np.zeros(3), V, R_IMU, 0.0)
    bound = 9.8 * roll_error * T / (1.0 - math.exp(-T / tau))
    assert slide == pytest.approx(bound, rel=1e-6)
    assert slide < 0.02 / 3.0  # under a third of the constraint's steady sigma
    # what the filter's own tilt sigma could make of it is not a slide
    _, slide = monitor.step(T, 0.0, g_lateral, np.zeros(3), V, R_IMU, 0.0, g_lateral)
    assert slide == 0.0
    # at rest the monitor is held: a coarse attitude a degree off reads as no slide
    monitor = SlideMonitor(tau)
    for _ in range(100):
        _, slide = monitor.step(T, 0.0, 9.8 * 1.0 * math.pi / 180.0, np.zeros(3), 0.0, R_IMU, 0.0)
    assert slide == 0.0


def test_the_unexplained_acceleration_is_zero_for_rolling_and_gravity_balanced() -> None:
    assert unexplained_lateral_acceleration(-0.2 * V, 0.0, 0.2, V) == 0.0
    # a car at rest on a cross slope: the tyres hold it against gravity's share
    assert unexplained_lateral_acceleration(0.3, -0.3, 0.0, 0.0) == 0.0
