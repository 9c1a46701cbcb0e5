"""The y range of an estimate's plot that shows the answer, not the start-up.

A state starts at its prior (installation angles at +-45' for 3 sigma, the misalignment
at degrees) and ends at fractions of an arcminute, so a plot scaled to the whole run is a
spike and a flat line. :class:`SettledRanges` keeps, per plot, the lowest and highest value
its series reach at each estimate; :meth:`SettledRanges.ranges` frames the last
:data:`SETTLED_FRACTION` of the run, which the finished recording's layout opens on (a
double click in the viewer shows the whole run again).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

SETTLED_FRACTION = 0.5  # the plots frame the last half of the run
MARGIN = 0.1  # of the span, above and below


class SettledRanges:
    """Feed :meth:`add` every estimate's plot values (entity path -> value); a series
    belongs to the plot whose origin is its parent path. Only plots under ``prefixes``
    are kept.

    The values are kept as rows, one table per set of entity names (a run's estimates
    all name the same ones), and reduced once in :meth:`ranges`: an estimate costs an
    append, not a pass over its sixty values."""

    def __init__(self, prefixes: Iterable[str]) -> None:
        self._prefixes = tuple(prefixes)
        self._first_t = math.nan
        self._last_t = math.nan
        # entity names -> (their plots, "" when not kept; times; rows of values)
        self._tables: dict[tuple[str, ...], tuple[list[str], list[float], list[list[float]]]]
        self._tables = {}

    def add(self, t: float, values: Mapping[str, float]) -> None:
        names = tuple(values)
        table = self._tables.get(names)
        if table is None:
            plots = [
                path.rsplit("/", 1)[0] if path.startswith(self._prefixes) else "" for path in names
            ]
            table = self._tables[names] = (plots, [], [])
        table[1].append(t)
        table[2].append(list(values.values()))
        if math.isnan(self._first_t):
            self._first_t = t
        self._last_t = t

    def ranges(self) -> dict[str, tuple[float, float]]:
        """Plot origin -> (low, high) over the settled part of the run, with a margin;
        empty before any estimate."""
        if math.isnan(self._first_t):
            return {}
        t0, t1 = self._first_t, self._last_t
        start = t0 + (1.0 - SETTLED_FRACTION) * (t1 - t0)
        low: dict[str, float] = {}
        high: dict[str, float] = {}
        for plots, times, rows in self._tables.values():
            settled = np.asarray(rows, dtype=float)[np.asarray(times) >= start]
            finite = np.isfinite(settled)
            lows = np.where(finite, settled, np.inf).min(axis=0, initial=np.inf)
            highs = np.where(finite, settled, -np.inf).max(axis=0, initial=-np.inf)
            for plot, lo_v, hi_v in zip(plots, lows.tolist(), highs.tolist(), strict=True):
                if plot and math.isfinite(lo_v):
                    low[plot] = min(low.get(plot, math.inf), lo_v)
                    high[plot] = max(high.get(plot, -math.inf), hi_v)
        out = {}
        for plot, lo_v in low.items():
            hi_v = high[plot]
            pad = MARGIN * (hi_v - lo_v) if hi_v > lo_v else max(1.0, abs(hi_v))
            out[plot] = (lo_v - pad, hi_v + pad)
        return out
