"""Health signals of the filter, as a trusted estimator publishes them (PX4 EKF2's
definitions, reimplemented): innovation test ratios (:class:`InnovationStats`) and IMU
vibration metrics.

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
from collections.abc import Sequence

import numpy as np

from compiled import jit

VIBRATION_TAU_S = 0.5  # low-pass time constant of the vibration metrics, s
VIBRATION_NAMES = ("coning", "hf_delta_angle", "hf_delta_velocity")
RATIO_NORMAL = 0.5  # test ratio: below, the measurement fits the model
RATIO_REJECT = 1.0  # above, the gate rejects the update


def test_ratio(nis: float, gate: float) -> float:
    """NIS over the gate's threshold (chi-square quantile of the measurement's
    dimension): above 1 the update is rejected."""
    return float(nis) / float(gate)


class InnovationStats:
    """What the updates of each measurement (by name) said: the mean NIS of all of them
    (accepted and rejected), the latest test ratio, the updates it was computed for and
    how many had it above :data:`RATIO_NORMAL` and :data:`RATIO_REJECT`, and the
    rejections: their count and each one's ``(t, name, NIS)``."""

    def __init__(self, names: Sequence[str]) -> None:
        self.rejected: dict[str, int] = dict.fromkeys(names, 0)
        self.rejections: list[tuple[float, str, float]] = []
        self.test_ratio: dict[str, float] = dict.fromkeys(names, math.nan)
        self.test_ratio_n: dict[str, int] = dict.fromkeys(names, 0)
        self.test_ratio_over_half: dict[str, int] = dict.fromkeys(names, 0)
        self.test_ratio_over_one: dict[str, int] = dict.fromkeys(names, 0)
        self._nis_sum: dict[str, float] = dict.fromkeys(names, 0.0)
        self._nis_n: dict[str, int] = dict.fromkeys(names, 0)

    def add(self, t: float, name: str, nis: float, gate: float | None, accepted: bool) -> None:
        """One update of ``name`` at ``t`` with its NIS, against ``gate`` (the chi-square
        threshold of its dimension; None: no test ratio) and whether it was applied."""
        self._nis_sum[name] += nis
        self._nis_n[name] += 1
        if gate is not None:
            ratio = test_ratio(nis, gate)
            self.test_ratio[name] = ratio
            self.test_ratio_n[name] += 1
            if ratio > RATIO_NORMAL:
                self.test_ratio_over_half[name] += 1
            if ratio > RATIO_REJECT:
                self.test_ratio_over_one[name] += 1
        if not accepted:
            self.rejected[name] += 1
            self.rejections.append((float(t), name, nis))

    def mean_nis(self) -> dict[str, float]:
        """The mean NIS of each measurement's updates (NaN: none yet)."""
        return {
            k: (self._nis_sum[k] / self._nis_n[k] if self._nis_n[k] else float("nan"))
            for k in self._nis_sum
        }


# the state of VibrationMetrics, one float64 array for the compiled step
_T, _DT, _PAIR, _A, _V, _CONING, _HF_A, _HF_V, _N = 0, 1, 2, 3, 6, 9, 10, 11, 12
_STATE_SIZE = 13


@jit
def vibration_step_f(
    s: np.ndarray, t: float, dtheta: np.ndarray, dv: np.ndarray, tau_s: float
) -> None:
    """One IMU sample into the state ``s`` of :class:`VibrationMetrics` (compiled
    kernel; the rules are the class's)."""
    ax, ay, az = dtheta[0], dtheta[1], dtheta[2]
    ux, uy, uz = dv[0], dv[1], dv[2]
    dt = t - s[_T]
    if not math.isfinite(t + ax + ay + az + ux + uy + uz):
        s[_PAIR], s[_DT] = 0.0, math.nan  # a bad sample breaks the pair
        return
    had_pair, dt_prev = s[_PAIR] != 0.0, s[_DT]
    px, py, pz = s[_A], s[_A + 1], s[_A + 2]
    qx, qy, qz = s[_V], s[_V + 1], s[_V + 2]
    s[_T], s[_DT], s[_PAIR] = t, dt, 1.0
    s[_A], s[_A + 1], s[_A + 2] = ax, ay, az
    s[_V], s[_V + 1], s[_V + 2] = ux, uy, uz
    if not had_pair or not dt > 0.0:
        return
    if math.isfinite(dt_prev) and abs(dt - dt_prev) > 0.5 * dt_prev:
        return
    cx, cy, cz = py * az - pz * ay, pz * ax - px * az, px * ay - py * ax
    coning = math.sqrt(cx * cx + cy * cy + cz * cz)
    ex, ey, ez = ax - px, ay - py, az - pz
    hf_a = math.sqrt(ex * ex + ey * ey + ez * ez)
    wx, wy, wz = ux - qx, uy - qy, uz - qz
    hf_v = math.sqrt(wx * wx + wy * wy + wz * wz)
    if not math.isfinite(coning + hf_a + hf_v):  # an absurd sample (the aligner rejects
        s[_PAIR] = 0.0  # it by the sensor's range) breaks the pair, never the metrics
        return
    if s[_N] == 0.0:
        s[_CONING], s[_HF_A], s[_HF_V] = coning, hf_a, hf_v
    else:
        k = 1.0 - math.exp(-dt / tau_s)
        s[_CONING] += k * (coning - s[_CONING])
        s[_HF_A] += k * (hf_a - s[_HF_A])
        s[_HF_V] += k * (hf_v - s[_HF_V])
    s[_N] += 1.0


@jit
def vibration_block_f(
    s: np.ndarray, t: np.ndarray, dtheta: np.ndarray, dv: np.ndarray, tau_s: float
) -> None:
    """:func:`vibration_step_f` for each of the samples ``t`` (k,), ``dtheta``, ``dv``
    (k, 3), in order."""
    for i in range(t.shape[0]):
        vibration_step_f(s, t[i], dtheta[i], dv[i], tau_s)


class VibrationMetrics:
    """The three vibration metrics (see the module docstring), fed one IMU sample at a
    time with :meth:`update`. A sample whose interval is not finite, not positive, or off
    the previous interval by more than half (a gap, a repeated time stamp) restarts the
    pair without updating the metrics; the first pair initialises the low-pass.

    The samples wait in a list until the metrics are read (or :data:`_PENDING_MAX` have
    come) and then go through one compiled pass: a run reads them 10 times a second and
    feeds them 200 times, and the compiled call per sample cost more than its maths."""

    __slots__ = ("_pending", "_s", "tau_s")

    def __init__(self, tau_s: float = VIBRATION_TAU_S) -> None:
        if not tau_s > 0.0:
            raise ValueError(f"tau_s = {tau_s}: the time constant must be positive")
        self.tau_s = float(tau_s)
        self._s = np.zeros(_STATE_SIZE)
        self._s[_T] = self._s[_DT] = math.nan
        self._pending: list[tuple[float, object, object]] = []

    def _state(self) -> np.ndarray:
        """The state with every pending sample applied."""
        if self._pending:
            t, dtheta, dv = zip(*self._pending, strict=True)
            self._pending = []
            vibration_block_f(
                self._s,
                np.array(t, dtype=float),
                np.array(dtheta, dtype=float).reshape(-1, 3),
                np.array(dv, dtype=float).reshape(-1, 3),
                self.tau_s,
            )
        return self._s

    @property
    def coning(self) -> float:
        return float(self._state()[_CONING])

    @property
    def hf_delta_angle(self) -> float:
        return float(self._state()[_HF_A])

    @property
    def hf_delta_velocity(self) -> float:
        return float(self._state()[_HF_V])

    @property
    def n(self) -> int:
        """Pairs that updated the metrics."""
        return int(self._state()[_N])

    def values(self) -> tuple[float, float, float]:
        """(coning rad^2, hf_delta_angle rad, hf_delta_velocity m/s); NaN before the
        first pair."""
        s = self._state()
        if s[_N] == 0.0:
            return (math.nan, math.nan, math.nan)
        c, a, v = s[_CONING : _HF_V + 1].tolist()
        return (c, a, v)

    def update_block(self, t: np.ndarray, dtheta: np.ndarray, dv: np.ndarray) -> None:
        """:meth:`update` for each of the samples ``t`` (k,) s, ``dtheta`` (k, 3) rad and
        ``dv`` (k, 3) m/s, in one compiled pass."""
        vibration_block_f(
            self._state(),
            np.ascontiguousarray(t, dtype=float),
            np.ascontiguousarray(dtheta, dtype=float),
            np.ascontiguousarray(dv, dtype=float),
            self.tau_s,
        )

    def update(self, t: float, dtheta: object, dv: object) -> None:
        """One IMU sample ending at ``t`` (s): increments ``dtheta`` (3,) rad, ``dv`` (3,)
        m/s (any sequence of three numbers)."""
        self._pending.append((t, dtheta, dv))
        if len(self._pending) >= _PENDING_MAX:
            self._state()


_PENDING_MAX = 1000  # samples held before a compiled pass (5 s at 200 Hz)
