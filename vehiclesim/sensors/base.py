"""What the sample-and-hold sensors (radar, odometer, barometer) share: sampling every
n-th physics step, and the first-order Gauss-Markov errors they drift with.

The IMU is not one of them: it integrates over its interval (increments), see
:mod:`vehiclesim.sensors.imu`.
"""

from __future__ import annotations

import math
from typing import Generic, TypeVar

import numpy as np

from compiled import jit
from vehiclesim.truth.truth_log import TruthColumns
from vehiclesim.truth.truth_row import TruthRow

M = TypeVar("M")


@jit
def gauss_markov_step(x: float, dt: float, sigma: float, tau: float, n: float) -> float:
    """Exact discrete step of dx/dt = -x/tau + w with stationary std ``sigma``;
    ``n`` is a standard normal draw."""
    phi = math.exp(-dt / tau)
    return phi * x + sigma * math.sqrt(max(0.0, 1.0 - phi * phi)) * n


class GaussMarkovError:
    """A first-order Gauss-Markov error (stationary std ``sigma``, correlation time
    ``tau`` s), exactly discretised at the sample times and started from its stationary
    distribution; keeps its history for scoring."""

    def __init__(self, sigma: float, tau: float) -> None:
        self.sigma, self.tau = sigma, tau
        self.value = 0.0
        self._t_last: float | None = None
        self._t: list[float] = []
        self._values: list[float] = []

    def step(self, t: float, n: float) -> float:
        """The error at time ``t`` (s) with the standard normal draw ``n``."""
        if self._t_last is None:
            x = self.sigma * n
        else:
            x = gauss_markov_step(self.value, t - self._t_last, self.sigma, self.tau, n)
        return self.hold(t, x)

    def steps(self, t: list[float], n: list[float]) -> list[float]:
        """:meth:`step` at each of the times ``t`` (s) with the draws ``n``, in order (one
        compiled pass)."""
        if not t:
            return []
        first = self._t_last is None
        x = _gauss_markov_series(
            np.array(t, dtype=float),
            np.array(n, dtype=float),
            self.value,
            math.nan if first else self._t_last,
            self.sigma,
            self.tau,
        ).tolist()
        self.value, self._t_last = x[-1], t[-1]
        self._t += t
        self._values += x
        return x

    def hold(self, t: float, x: float) -> float:
        """Set the error at ``t`` to ``x`` (an ideal sensor holds it at zero)."""
        self.value = x
        self._t_last = t
        self._t.append(t)
        self._values.append(x)
        return x

    def series(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, value)`` arrays, one entry per sample."""
        return np.array(self._t), np.array(self._values)

    def latest(self, k: int) -> list[float]:
        """The values of the last ``k`` samples, oldest first (a block's, without
        copying the whole history as :meth:`series` does)."""
        return self._values[len(self._values) - k :]


@jit
def _gauss_markov_series(
    t: np.ndarray, n: np.ndarray, x: float, t_last: float, sigma: float, tau: float
) -> np.ndarray:
    """The errors of :meth:`GaussMarkovError.step` at ``t`` with draws ``n`` from the
    value ``x`` at ``t_last`` (NaN: none yet, the first is drawn stationary)."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        if i == 0 and math.isnan(t_last):
            x = sigma * n[i]
        else:
            x = gauss_markov_step(x, t[i] - t_last, sigma, tau, n[i])
        out[i] = x
        t_last = t[i]
    return out


class DecimatingSensor(Generic[M]):
    """Samples every ``physics_rate_hz / rate_hz``-th physics step, from step 0 on;
    subclasses give :meth:`sample`."""

    name = "sensor"

    def __init__(self, rate_hz: int, physics_rate_hz: int) -> None:
        if physics_rate_hz % rate_hz:
            raise ValueError(f"{self.name} rate must divide the physics rate")
        self.decimation = physics_rate_hz // rate_hz
        self._k = 0

    def step(self, row: TruthRow) -> M | None:
        """Feed every physics step's truth row; a message at the sensor's rate."""
        k = self._k
        self._k += 1
        if k % self.decimation:
            return None
        return self.sample(row)

    def sample_rows(self, n: int) -> range:
        """Advance over the next ``n`` physics steps without their rows: the indices
        (0 ... n-1) of those at which :meth:`step` would sample, for :meth:`sample` to be
        called with their rows, in order."""
        first = -self._k % self.decimation
        self._k += n
        return range(first, n, self.decimation)

    def sample(self, row: TruthRow) -> M:
        raise NotImplementedError

    def sample_block(self, truth: TruthColumns, rows: range) -> list[M]:
        """What :meth:`sample` gives on each of ``truth``'s ``rows`` in turn (from
        :meth:`sample_rows`), computed on the columns, equal to it bit for bit."""
        raise NotImplementedError
