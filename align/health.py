"""Health signals of the filter, as a trusted estimator publishes them (PX4 EKF2's
definitions, reimplemented): innovation test ratios and IMU vibration metrics.

Test ratio of one measurement update: ``NIS / gate``, the normalised innovation squared
over the chi-square gate of its dimension (for a scalar measurement EKF2's
``innovation^2 / (gate_sigma^2 * innovation variance)``). Below 0.5 the measurement fits
the model; above 1 the gate rejected it.

Vibration metrics, each a first-order low-pass (time constant ``tau_s``) of a quantity
formed from two consecutive IMU increments (``dtheta`` rad, ``dv`` m/s, so the values
are per IMU interval and scale with the IMU rate):

* ``coning``            |dtheta_prev x dtheta|, rad^2: the angular increment's
  direction rotating from sample to sample (coning vibration);
* ``hf_delta_angle``    |dtheta - dtheta_prev|, rad: high-frequency gyro content;
* ``hf_delta_velocity`` |dv - dv_prev|, m/s: high-frequency accelerometer content.

EKF2 uses a fixed 0.01 per sample (0.5 s at 200 Hz); here the coefficient follows the
sample interval, ``1 - exp(-dt / tau_s)``, so a varying rate keeps the time constant.
"""

from __future__ import annotations

import math

import numpy as np

VIBRATION_TAU_S = 0.5  # low-pass time constant of the vibration metrics, s
VIBRATION_NAMES = ("coning", "hf_delta_angle", "hf_delta_velocity")
RATIO_NORMAL = 0.5  # test ratio: below, the measurement fits the model
RATIO_REJECT = 1.0  # above, the gate rejects the update


def test_ratio(nis: float, gate: float) -> float:
    """NIS over the gate's threshold (chi-square quantile of the measurement's
    dimension): above 1 the update is rejected."""
    return float(nis) / float(gate)


class VibrationMetrics:
    """The three vibration metrics (see the module docstring), fed one IMU sample at a
    time with :meth:`update`. A sample whose interval is not finite, not positive, or off
    the previous interval by more than half (a gap, a repeated time stamp) restarts the
    pair without updating the metrics; the first pair initialises the low-pass."""

    __slots__ = (
        "_a",
        "_dt",
        "_t",
        "_v",
        "coning",
        "hf_delta_angle",
        "hf_delta_velocity",
        "n",
        "tau_s",
    )

    def __init__(self, tau_s: float = VIBRATION_TAU_S) -> None:
        if not tau_s > 0.0:
            raise ValueError(f"tau_s = {tau_s}: the time constant must be positive")
        self.tau_s = float(tau_s)
        self.coning = 0.0
        self.hf_delta_angle = 0.0
        self.hf_delta_velocity = 0.0
        self.n = 0  # pairs that updated the metrics
        self._t = math.nan
        self._dt = math.nan
        self._a: tuple[float, float, float] | None = None
        self._v: tuple[float, float, float] | None = None

    def values(self) -> tuple[float, float, float]:
        """(coning rad^2, hf_delta_angle rad, hf_delta_velocity m/s); NaN before the
        first pair."""
        if self.n == 0:
            return (math.nan, math.nan, math.nan)
        return (self.coning, self.hf_delta_angle, self.hf_delta_velocity)

    def update(self, t: float, dtheta: object, dv: object) -> None:
        """One IMU sample ending at ``t`` (s): increments ``dtheta`` (3,) rad, ``dv`` (3,)
        m/s (any sequence of three numbers)."""
        ax, ay, az = np.asarray(dtheta, dtype=float).tolist()
        ux, uy, uz = np.asarray(dv, dtype=float).tolist()
        dt = t - self._t
        if not math.isfinite(t + ax + ay + az + ux + uy + uz):
            self._a, self._dt = None, math.nan  # a bad sample breaks the pair
            return
        a_prev, v_prev, dt_prev = self._a, self._v, self._dt
        self._t, self._a, self._v, self._dt = t, (ax, ay, az), (ux, uy, uz), dt
        if a_prev is None or v_prev is None or not dt > 0.0:
            return
        if math.isfinite(dt_prev) and abs(dt - dt_prev) > 0.5 * dt_prev:
            return
        px, py, pz = a_prev
        cx, cy, cz = py * az - pz * ay, pz * ax - px * az, px * ay - py * ax
        coning = math.sqrt(cx * cx + cy * cy + cz * cz)
        hf_a = math.hypot(ax - px, ay - py, az - pz)
        hf_v = math.hypot(ux - v_prev[0], uy - v_prev[1], uz - v_prev[2])
        if not math.isfinite(coning + hf_a + hf_v):  # an absurd sample (the aligner rejects
            self._a = None  # it by the sensor's range) breaks the pair, never the metrics
            return
        if self.n == 0:
            self.coning, self.hf_delta_angle, self.hf_delta_velocity = coning, hf_a, hf_v
        else:
            k = 1.0 - math.exp(-dt / self.tau_s)
            self.coning += k * (coning - self.coning)
            self.hf_delta_angle += k * (hf_a - self.hf_delta_angle)
            self.hf_delta_velocity += k * (hf_v - self.hf_delta_velocity)
        self.n += 1
