"""The constraint's correlated-error factor (align.constraint_guard.correlation_factor): the
variance of a mean of AR(1) errors over that of independent ones, from the residuals alone,
and the guard that applies it to the constraint's lateral R."""

from __future__ import annotations

import numpy as np
import pytest

from align.aligner_config import AlignerConfig
from align.constraint_guard import ConstraintGuard, correlation_factor
from align.measurements import Measurement


def _ar1(rho: float, n: int, rng: np.random.Generator) -> np.ndarray:
    e = np.empty(n)
    e[0] = rng.normal()
    for k in range(1, n):
        e[k] = rho * e[k - 1] + np.sqrt(1.0 - rho**2) * rng.normal()
    return e


def test_white_residuals_keep_their_variance() -> None:
    rng = np.random.default_rng(3)
    factors = [correlation_factor(0.011 * rng.normal(size=20), 25.0) for _ in range(2000)]
    # rho of 20 white samples scatters about -1/20 with a sigma near 0.2: the factor is
    # 1 about half the time and stays below 2 nearly always
    assert np.median(factors) == pytest.approx(1.0, abs=0.05)
    assert np.mean(np.array(factors) > 2.0) < 0.06


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_correlated_residuals_weigh_as_their_effective_samples(rho: float) -> None:
    """Over long AR(1) records the factor converges to (1 + rho) / (1 - rho), which is
    what the variance of their mean says: checked against the sample variance of means."""
    rng = np.random.default_rng(4)
    e = _ar1(rho, 200_000, rng)
    expected = (1 + rho) / (1 - rho)
    assert correlation_factor(e, 1e9) == pytest.approx(expected, rel=0.03)
    means = e[: 200_000 // 400 * 400].reshape(-1, 400).mean(axis=1)
    assert means.var() * 400 == pytest.approx(expected, rel=0.15)


def test_offset_and_limits() -> None:
    # a heading error offsets every residual alike: an offset is not correlation
    rng = np.random.default_rng(5)
    r = rng.normal(size=20)
    assert correlation_factor(r + 0.3, 25.0) == pytest.approx(correlation_factor(r, 25.0))
    ramp = np.linspace(0.0, 1.0, 20)  # a drift: lag-1 autocorrelation 0.85 over 20 samples
    assert correlation_factor(ramp, 25.0) == pytest.approx(1.85 / 0.15, rel=0.01)
    assert correlation_factor(ramp, 5.0) == 5.0  # capped
    assert correlation_factor(np.zeros(20), 25.0) == 1.0
    assert correlation_factor(np.array([1.0, 2.0]), 25.0) == 1.0  # too few to say


class _Point:
    """The part of a linearisation point the guard's straight-road test reads."""

    def __init__(self, omega_z: float, speed: float) -> None:
        self.omega_nb_m = np.array([0.0, 0.0, omega_z])
        self.speed = speed


TURN = _Point(0.3, 15.0)  # 4.5 m/s^2 at 15 m/s: the turn's slip well above 0.02 m/s
STRAIGHT = _Point(0.0, 15.0)


def test_guard_scales_only_the_lateral_variance_once_its_window_is_full() -> None:
    cfg = AlignerConfig(nhc_correlation_updates=5, slide_window_s=None)
    guard = ConstraintGuard(cfg, [])
    H = np.zeros((2, 26))
    R = np.diag([0.02**2, 0.03**2])
    x = np.zeros(26)
    seen = []
    for k in range(8):  # a slowly growing residual: strongly correlated
        m = Measurement("nhc", np.array([0.01 * k, 0.0]), H, R)
        assert not guard.leave_out(None, m, x, np.eye(26))  # type: ignore[arg-type]
        seen.append(guard.correlated(TURN, m).R)
    for out in seen[:4]:  # the window not yet full: unchanged
        np.testing.assert_array_equal(out, R)
    for k, out in enumerate(seen[4:], start=4):
        window = 0.01 * np.arange(k - 4, k + 1)  # the last five residuals
        factor = correlation_factor(window, 25.0)
        assert factor > 2.0
        assert out[0, 0] == pytest.approx(R[0, 0] * factor)
        assert out[1, 1] == R[1, 1] and out[0, 1] == 0.0
    assert guard.counts["correlated_updates"] == 4
    assert guard.correlated(STRAIGHT, m) is m  # on a straight: never
    off = ConstraintGuard(AlignerConfig(nhc_correlation_updates=0, slide_window_s=None), [])
    m = Measurement("nhc", np.array([0.1, 0.0]), H, R)
    off.leave_out(None, m, x, np.eye(26))  # type: ignore[arg-type]
    assert off.correlated(TURN, m) is m
