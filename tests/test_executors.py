"""run_jobs: the caller's own preparation overlaps the jobs that run elsewhere."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from vehiclesim.analysis.executors import run_jobs


def _mark_started(folder: str, k: int) -> int:
    """A job that leaves a file when it starts, then takes a while."""
    (Path(folder) / f"started_{k}").touch()
    time.sleep(0.5)
    return k * k


def _a_job_started(folder: Path, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if any(folder.glob("started_*")):
            return True
        time.sleep(0.01)
    return False


def test_meanwhile_runs_while_the_workers_have_the_jobs(tmp_path: Path) -> None:
    seen = []

    def meanwhile() -> None:
        # a job has started before meanwhile returns: it was not held back behind it
        seen.append(_a_job_started(tmp_path, 20.0))

    jobs = [(str(tmp_path), k) for k in range(3)]
    results = dict(run_jobs(_mark_started, jobs, workers=2, meanwhile=meanwhile))
    assert seen == [True]
    assert {job[1]: r for job, r in results.items()} == {0: 0, 1: 1, 2: 4}


def test_in_this_process_meanwhile_comes_before_the_first_job(tmp_path: Path) -> None:
    order: list[str] = []

    def meanwhile() -> None:
        order.append("meanwhile" if not list(tmp_path.glob("started_*")) else "late")

    out = [r for _, r in run_jobs(_mark_started, [(str(tmp_path), 2)], meanwhile=meanwhile)]
    assert order == ["meanwhile"] and out == [4]


def test_a_failing_meanwhile_is_raised_and_the_queued_jobs_are_not_started(
    tmp_path: Path,
) -> None:
    def meanwhile() -> None:
        raise RuntimeError("preparation failed")

    jobs = [(str(tmp_path), k) for k in range(6)]
    with pytest.raises(RuntimeError, match="preparation failed"):
        list(run_jobs(_mark_started, jobs, workers=2, meanwhile=meanwhile))
    # the two workers had taken one job each (perhaps one more queued), not all six
    assert len(list(tmp_path.glob("started_*"))) < 6
