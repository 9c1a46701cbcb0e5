"""A ``dask worker`` preload that readies a worker for campaign trials as it starts:

    .venv/bin/dask worker tcp://HOST:8786 --nthreads 1 --preload vehiclesim.analysis.dask_preload

A fresh worker process pays for its imports (PyBullet, numba, the project) and for
loading each compiled kernel from numba's cache on its first trial: 2.5-3.5 s measured,
which forked local workers inherit from their parent instead. The preload spends them
at start-up by driving a short trial once (in a temporary folder, removed), so the
campaign's first trials on that worker run at full speed.

It also takes the worker's event loop off the trials' back (:func:`quiet`): a trial runs
in a worker thread, and the loop's thread takes the interpreter from it for Dask's
statistical profiler every 10 ms and for its tick every 20 ms. A worker started without
the preload keeps Dask's defaults (and its dashboard's profile).
"""

from __future__ import annotations

import logging
import time
from typing import Any

WARM_UP_SCENARIO = "trajectory2"  # the real car's step, sensors and filter: most kernels
WARM_UP_S = 2.0  # simulated seconds: enough to call every kernel of a trial once


def warm_up() -> float:
    """Drive one short trial in this process; the wall time it took, s."""
    t0 = time.perf_counter()
    from vehiclesim.analysis.trials import seed_trials
    from vehiclesim.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(WARM_UP_SCENARIO), duration_s=WARM_UP_S)
    seed_trials(scenario.model_dump_json(), ("full",), 0)
    return time.perf_counter() - t0


QUIET_TICK_MS = 1000.0  # the loop's tick, which warns of a blocked loop (Dask's: 20 ms)


def quiet(worker: Any) -> None:
    """Stop the worker's statistical profiler and slow its tick to :data:`QUIET_TICK_MS`.

    Both run on the event loop's thread and take the interpreter from the trial's thread
    each time: trials of 60 s of trajectory 2 on a 2-worker ``LocalCluster`` took
    4.23-4.84 s each (3.9-4.3 s of their thread's CPU) with Dask's defaults, 3.87-4.22 s
    (3.8-4.1 s) with the profiler off and a 1 s tick (8 trials a round, three rounds
    each, alternating; two forked local workers: 3.86-4.02 s)."""
    callbacks = worker.periodic_callbacks
    # as ``distributed.worker.profile.enabled: false`` leaves them out (the hook runs
    # before the worker starts its callbacks; stopped too, should it run after)
    for name in ("profile", "profile-cycle"):
        profiler = callbacks.pop(name, None)
        if profiler is not None:
            profiler.stop()
    if "tick" in callbacks:
        callbacks["tick"].callback_time = QUIET_TICK_MS


def dask_setup(worker: Any) -> None:
    """Dask's preload hook, called once as the worker starts."""
    quiet(worker)
    seconds = warm_up()
    logging.getLogger("distributed.worker").info(
        "vehiclesim preload: worker warmed for campaign trials in %.1f s", seconds
    )
