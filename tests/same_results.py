"""What two runs of the same inputs share: the test helper comparing their folders."""

from __future__ import annotations

import json
from pathlib import Path

WALL_CLOCK = ("created_utc", "wall_time_s", "real_time_factor")  # differ run to run


def assert_same_results(a: Path, b: Path) -> None:
    """``alignment.csv`` equal to the byte (and more than a few rows), ``summary.json``
    equal to the bit but for its wall-clock fields."""
    tables = [(d / "alignment.csv").read_bytes() for d in (a, b)]
    assert len(tables[0]) > 10_000 and tables[0] == tables[1]
    summaries = [json.loads((d / "summary.json").read_text()) for d in (a, b)]
    for summary in summaries:
        for key in WALL_CLOCK:
            summary.pop(key)
    assert summaries[0] == summaries[1]
