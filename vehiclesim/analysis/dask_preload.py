"""A ``dask worker`` preload that readies a worker for campaign trials as it starts:

    .venv/bin/dask worker tcp://HOST:8786 --nthreads 1 --preload vehiclesim.analysis.dask_preload

A fresh worker process pays for its imports (PyBullet, numba, the project) and for
loading each compiled kernel from numba's cache on its first trial: 2.5-3.5 s measured,
which forked local workers inherit from their parent instead. The preload spends them
at start-up by driving a short trial once (in a temporary folder, removed), so the
campaign's first trials on that worker run at full speed.
"""

from __future__ import annotations

import logging
import time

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


def dask_setup(worker: object) -> None:
    """Dask's preload hook, called once as the worker starts."""
    seconds = warm_up()
    logging.getLogger("distributed.worker").info(
        "vehiclesim preload: worker warmed for campaign trials in %.1f s", seconds
    )
