"""Where campaign work runs: local processes by default, a Dask cluster when asked.

:func:`run_jobs` maps a pure function over argument tuples and yields ``(job, result)``
as each finishes, so a campaign can store and report results while the rest run. The
work function and its arguments must be picklable (module-level function, plain data).
On a ``dask.distributed`` cluster the workers need this project installed (the same
``.venv``): start them with ``dask scheduler`` and ``dask worker ADDRESS`` from it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

J = TypeVar("J", bound=tuple[Any, ...])


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[J],
    workers: int = 1,
    scheduler: str | None = None,
    meanwhile: Callable[[], object] | None = None,
) -> Iterator[tuple[J, Any]]:
    """``fn(*job)`` for every job, yielded as ``(job, result)`` in completion order.

    ``scheduler``: the address of a ``dask.distributed`` scheduler (``tcp://host:8786``)
    or a ``distributed.Client``; otherwise ``workers`` local processes (1: in this process,
    in order). An exception in a job is raised here, after the results before it.
    ``meanwhile``: the caller's own preparation, called here once the jobs have gone to
    their workers (before the first job when they run in this process), so that it
    overlaps them instead of delaying their start.
    """
    if scheduler is not None:
        yield from _dask_jobs(fn, jobs, scheduler, meanwhile)
    elif workers <= 1 or len(jobs) <= 1:
        if meanwhile is not None:
            meanwhile()
        for job in jobs:
            yield job, fn(*job)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            # a forking pool starts all its workers at the first submit: what meanwhile
            # imports is not copied into them
            futures = {pool.submit(fn, *job): job for job in jobs}
            try:
                if meanwhile is not None:
                    meanwhile()
                for done in as_completed(futures):
                    yield futures[done], done.result()
            finally:  # stopped early (an error, Ctrl-C): do not start what is queued
                for f in futures:
                    f.cancel()


def _dask_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[J],
    scheduler: Any,
    meanwhile: Callable[[], object] | None,
) -> Iterator[tuple[J, Any]]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        # pure=False: a job is submitted once per call even if an equal one ran before
        futures = {client.submit(fn, *job, pure=False): job for job in jobs}
        try:
            if meanwhile is not None:
                meanwhile()
            for done in dask_completed(list(futures)):
                yield futures[done], done.result()
        finally:
            client.cancel(list(futures))
    finally:
        if client is not scheduler:
            client.close()
