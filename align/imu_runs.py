"""Runs of IMU samples on the aligner's regular path, found in one compiled pass.

:meth:`~align.aligner.Aligner.on_imu` checks every sample before the navigators take it:
finite, later than the last, inside the sensor's range, no gap (at most 1.5 nominal
intervals since the last), the aiding speed neither going stale nor coming back. A
sample that passes all of them only advances the navigators and follows the nominal
interval (clock jitter); everything else (a fault, a gap to bridge, a dropout's start or
end) is an event the Python code reports. :func:`regular_run` finds how far a run of
samples (arrays) stays on that regular path, and where the filter's next step falls in
it, with the very arithmetic of ``on_imu``, so that
:meth:`~align.aligner.Aligner.on_imu_run` gives the same bits as feeding the samples one
by one; the speed and barometer messages between the samples go with them when every
one is accepted (the aiding speed each sample sees is an argument). Times in s,
increments ``dtheta`` (rad) and ``dv`` (m/s) in b.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from align.messages import BaroSample, SpeedSample
from compiled import jit

T_SPEED, SPEED, KNOWN, INVALID = range(4)
"""Columns of the aiding speed state :func:`regular_run` takes, one row a sample:
the time (s) and the raw value (m/s) of the latest accepted speed, whether one has
arrived (1.0) and whether the latest aiding sample was flagged invalid (1.0)."""


def speed_fault(
    s: SpeedSample,
    t_last: float,
    last: float | None,
    max_speed: float,
    max_step: float,
    timeout: float,
) -> str | None:
    """What is wrong with the speed sample ``s`` after the accepted speed ``last`` (m/s,
    None: none yet) at ``t_last`` (s): "speed_invalid", "speed_nonfinite", "speed_time",
    "speed_spike" (above ``max_speed``, or more than ``max_step`` from a speed at most
    ``timeout`` s old), or None (accepted)."""
    if not s.valid and math.isfinite(s.t):
        return "speed_invalid"
    if not (math.isfinite(s.t) and math.isfinite(s.speed)):
        return "speed_nonfinite"
    if s.t <= t_last:
        return "speed_time"
    # the step test only against a fresh speed: after a dropout the car may have changed
    # speed by any amount
    if abs(s.speed) > max_speed or (
        last is not None and s.t - t_last <= timeout and abs(s.speed - last) > max_step
    ):
        return "speed_spike"
    return None


def baro_fault(b: BaroSample, t_last: float) -> str | None:
    """What is wrong with the barometer sample ``b`` after one at ``t_last`` (s):
    "baro_nonfinite", "baro_time", or None (accepted)."""
    if not (math.isfinite(b.t) and math.isfinite(b.height)):
        return "baro_nonfinite"
    if b.t <= t_last:
        return "baro_time"
    return None


def accepted_ahead(
    aiding: Sequence[Sequence[SpeedSample | BaroSample]],
    k: int,
    n: int,
    speed: tuple[float, float, float, float],
    t_baro: float,
    max_speed: float,
    max_step: float,
    timeout: float,
) -> tuple[int, np.ndarray, list[tuple[int, BaroSample]]]:
    """How far (to sample ``stop <= n``) the messages ``aiding[k + 1 ..]`` before the
    samples after ``k`` would all be accepted (:func:`speed_fault`, :func:`baro_fault`),
    after the aiding ``speed`` state (a row of :data:`T_SPEED` ..) and a barometer sample
    at ``t_baro``; the speed each sample ``k .. stop - 1`` would see (rows) and the
    barometer samples on the way (sample index, message)."""
    t_last, last = speed[T_SPEED], speed[SPEED] if speed[KNOWN] else None
    rows, baros, stop = [speed], [], k + 1
    while stop < n:
        for msg in aiding[stop]:
            if isinstance(msg, SpeedSample):
                if speed_fault(msg, t_last, last, max_speed, max_step, timeout) is not None:
                    return stop, np.array(rows), baros
                t_last, last = float(msg.t), float(msg.speed)
                speed = (t_last, last, 1.0, 0.0)
            else:
                if baro_fault(msg, t_baro) is not None:
                    return stop, np.array(rows), baros
                t_baro = float(msg.t)
                baros.append((stop, msg))
        rows.append(speed)
        stop += 1
    return stop, np.array(rows), baros


@jit
def regular_run(
    t: np.ndarray,
    dtheta: np.ndarray,
    dv: np.ndarray,
    k0: int,
    k1: int,
    t_imu: float,
    imu_dt: float,
    gyro_range: float,
    accel_range: float,
    speeds: np.ndarray,
    speed_timeout: float,
    fresh: bool,
    t_update: float,
    update_interval: float,
) -> tuple[int, bool, float]:
    """``(k, due, imu_dt)``: the samples ``k0 .. k - 1`` (``k <= k1``) of ``t`` (n,),
    ``dtheta``, ``dv`` (n, 3) are regular after the last sample at ``t_imu`` with the
    nominal interval ``imu_dt`` (the interval it follows to after them, the third value);
    ``due``: the filter steps after sample ``k - 1`` (``update_interval`` s or more after
    the last step at ``t_update``), where the run stops.

    ``gyro_range`` (rad/s), ``accel_range`` (m/s^2): the sensor's. ``speeds`` (m, 4): the
    aiding speed each sample from ``k0`` on sees (columns :data:`T_SPEED` ..
    :data:`INVALID`; the last row holds for the samples after the m-th), stale after
    ``speed_timeout`` s; ``fresh``: whether it was fresh at the last sample: the sample
    where it would turn stale (or fresh) is left to the caller.
    """
    k = k0
    while k < k1:
        tk = t[k]
        ax, ay, az = dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]
        ux, uy, uz = dv[k, 0], dv[k, 1], dv[k, 2]
        if not math.isfinite(tk + ax + ay + az + ux + uy + uz):
            break
        dt = tk - t_imu
        if dt <= 0.0:
            break
        cover = min(dt, imu_dt)
        g_lim = gyro_range * cover * (1.0 - 1e-6)
        a_lim = accel_range * cover * (1.0 - 1e-6)
        if max(abs(ax), abs(ay), abs(az)) >= g_lim or max(abs(ux), abs(uy), abs(uz)) >= a_lim:
            break
        if dt > 1.5 * imu_dt:
            break
        i = min(k - k0, speeds.shape[0] - 1)
        if (
            speeds[i, KNOWN] != 0.0
            and ((tk - speeds[i, T_SPEED] <= speed_timeout) and speeds[i, INVALID] == 0.0) != fresh
        ):
            break
        imu_dt += 0.01 * (dt - imu_dt)
        t_imu = tk
        k += 1
        if tk - t_update >= update_interval:
            return k, True, imu_dt
    return k, False, imu_dt
