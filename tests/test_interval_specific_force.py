"""The filter interval's mean specific force in n, against the exact mean on a body that
spins in a constant specific force (the nervous driver's spins on ice: 100 deg/s)."""

from __future__ import annotations

import numpy as np
import pytest

from align.navigator import interval_mean_specific_force_n
from align.rotations import rotation_matrix_from_rotvec

T = 0.1  # s, the filter interval at 10 Hz


def _spin_increments(
    rate_b: np.ndarray, f_n: np.ndarray, C0: np.ndarray, steps: int = 20000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body rotating at the constant rate ``rate_b`` (rad/s, b) from ``C0`` for T in the
    constant specific force ``f_n`` (n): the summed increments dtheta_b, dv_b (midpoint
    rule on a fine grid) and the end attitude."""
    dt = T / steps
    t = (np.arange(steps) + 0.5) * dt
    dv = np.zeros(3)
    for tk in t:
        C = C0 @ rotation_matrix_from_rotvec(rate_b * tk)
        dv += C.T @ f_n * dt
    return rate_b * T, dv, C0 @ rotation_matrix_from_rotvec(rate_b * T)


@pytest.mark.parametrize("rate_deg_s", [100.0, 30.0, 5.0])
def test_mean_specific_force_follows_the_turn(rate_deg_s: float) -> None:
    f_n = np.array([8.0, 2.0, 9.8])  # a sideways 0.8 g and gravity
    C0 = rotation_matrix_from_rotvec(np.array([0.02, -0.03, 0.7]))
    rate_b = np.radians(rate_deg_s) * np.array([0.05, -0.1, 1.0])
    dtheta, dv, C_end = _spin_increments(rate_b, f_n, C0)
    got = interval_mean_specific_force_n(C_end, dtheta, dv, T)
    lagging = C_end @ dv / T  # the end attitude alone: half the interval's turn behind
    half_turn = np.linalg.norm(dtheta) / 2.0
    horizontal = np.linalg.norm(f_n[:2])
    # the end attitude's error is the half turn of the sideways force (first order) ...
    assert np.linalg.norm(lagging - f_n) == pytest.approx(horizontal * half_turn, rel=0.1)
    # ... the mid-interval rotation leaves the second-order remainder: 1/2 (half turn)^2
    # of the first-order turn back, 1/6 of it of the mean over the interval
    assert np.linalg.norm(got - f_n) < (0.5 + 1.0 / 6.0) * horizontal * half_turn**2 + 1e-9


def test_no_turn_no_change() -> None:
    C = rotation_matrix_from_rotvec(np.array([0.1, 0.2, -0.3]))
    dv = np.array([0.3, -0.2, 0.98])
    got = interval_mean_specific_force_n(C, np.zeros(3), dv, T)
    np.testing.assert_allclose(got, C @ dv / T, rtol=0, atol=1e-15)
