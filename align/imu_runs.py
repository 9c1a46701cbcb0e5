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

import numpy as np

from compiled import jit

T_SPEED, SPEED, KNOWN, INVALID = range(4)
"""Columns of the aiding speed state :func:`regular_run` takes, one row a sample:
the time (s) and the raw value (m/s) of the latest accepted speed, whether one has
arrived (1.0) and whether the latest aiding sample was flagged invalid (1.0)."""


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
