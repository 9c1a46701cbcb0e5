"""The slide monitor (align.constraint_guard.SlideMonitor) on residual series it must and must
not call a slide, and its threshold against the numbers it is built from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from align.constraint_guard import SlideMonitor, slide_threshold

DT = 0.1  # the filter's update interval, s
SIGMA_LATERAL = 0.02  # m/s, the constraint's steady sigma


def _run(
    residuals: np.ndarray,
    corrections: np.ndarray | None = None,
    straight: bool = False,
    threshold: float | None = None,
) -> np.ndarray:
    """Sliding flags of a monitor fed ``residuals`` (m/s) at 10 Hz; ``corrections``: what
    the filter's update took off each residual (it must not count as a change)."""
    mon = SlideMonitor(1.0)
    thr = threshold if threshold is not None else slide_threshold(1.0, SIGMA_LATERAL, 0, 0, 0, 0)
    flags = []
    offset = 0.0
    for k, r in enumerate(residuals):
        seen = r - offset
        flags.append(mon.observe(k * DT, seen, thr, straight))
        if corrections is not None:
            offset += corrections[k]
            mon.corrected(seen - corrections[k])
    return np.array(flags)


def test_threshold_is_three_sigma_of_the_change_the_model_allows() -> None:
    # the constraint's error alone, at both ends of the window
    assert slide_threshold(1.0, 0.02, 0, 0, 0, 0) == pytest.approx(3 * math.sqrt(2) * 0.02)
    # a 1 deg roll sigma turns 0.17 m/s^2 of gravity sideways: 0.5 m/s in 1 s at 3 sigma
    thr = slide_threshold(1.0, 0.0, math.radians(1.0), 0, 0, 0, gravity=9.8)
    assert thr == pytest.approx(3 * 9.8 * math.radians(1.0))
    # a heading sigma counts with the change of speed only
    assert slide_threshold(2.0, 0.0, 0, 0, 0.01, 3.0) == pytest.approx(3 * 2.0 * 3.0 * 0.01)
    assert slide_threshold(2.0, 0.0, 0, 0, 0.01, 0.0) == 0.0


def test_the_constraints_own_noise_and_a_heading_offset_are_no_slide() -> None:
    rng = np.random.default_rng(1)
    # the real car's sideways velocity about the turn-slip model: 0.005 m/s of white noise
    # (align.aligner_config, the configured 0.02 m/s is its bound), on top of a constant
    # V * dpsi of 0.15 m/s: 600 s of it is never a slide
    residuals = 0.15 + 0.005 * rng.normal(size=6000)
    assert not _run(residuals).any()
    # at the configured sigma a change passes the threshold with the normal tail's 0.27 %
    flags = _run(0.15 + SIGMA_LATERAL * rng.normal(size=6000))
    starts = np.count_nonzero(flags[1:] & ~flags[:-1])
    assert 0 < starts < 0.0027 * 6000


def test_a_drift_is_a_slide_until_the_residual_is_back_and_steady() -> None:
    t = np.arange(0.0, 40.0, DT)
    # slip-side's first icy turn: the rear axle drifts at 0.14 m/s^2 from 10 s for 9 s,
    # is caught in 3 s and the residual is back at its level
    drift = np.clip(t - 10.0, 0.0, 9.0) * 0.14 - np.clip(t - 19.0, 0.0, 3.0) * 0.42
    flags = _run(drift)
    sliding = t[flags]
    assert 10.0 < sliding[0] < 11.0  # 0.085 m/s reached after 0.6 s
    # back at its level at 22 s, steady for twice the window after the last fast change
    assert 23.0 <= sliding[-1] <= 25.0
    assert flags[(t > sliding[0]) & (t < sliding[-1])].all()  # one slide, not several


def test_a_residual_that_stays_off_ends_the_slide_only_on_a_straight() -> None:
    t = np.arange(0.0, 30.0, DT)
    step = np.clip(t - 10.0, 0.0, 2.0) * 0.2  # 0.4 m/s sideways, and it stays
    assert _run(step, straight=False)[t > 20.0].all()
    assert not _run(step, straight=True)[t > 15.0].any()


def test_the_filters_own_corrections_do_not_count() -> None:
    # the IMU moves the residual not at all; every second the filter's update takes 0.3
    # m/s off it (4 times the threshold within the window)
    n = 600
    corrections = np.where(np.arange(n) % 10 == 0, 0.3, 0.0)
    assert not _run(np.zeros(n), corrections).any()
    # the same residuals, seen as if the IMU had moved them, are a slide
    seen = -np.concatenate(([0.0], np.cumsum(corrections)[:-1]))
    assert _run(seen).any()
