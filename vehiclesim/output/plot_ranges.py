"""The y range of an estimate's plot that shows the answer, not the start-up.

A state starts at its prior (installation angles at +-45' for 3 sigma, the misalignment
at degrees) and ends at fractions of an arcminute, so a plot scaled to the whole run is a
spike and a flat line. :class:`SettledRanges` keeps, per plot, the lowest and highest value
its series reach at each estimate; :meth:`SettledRanges.ranges` frames the last
:data:`SETTLED_FRACTION` of the run, which the finished recording's layout opens on (a
double click in the viewer shows the whole run again).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

SETTLED_FRACTION = 0.5  # the plots frame the last half of the run
MARGIN = 0.1  # of the span, above and below


class SettledRanges:
    """Feed :meth:`add` every estimate's plot values (entity path -> value); a series
    belongs to the plot whose origin is its parent path. Only plots under ``prefixes``
    are kept."""

    def __init__(self, prefixes: Iterable[str]) -> None:
        self._prefixes = tuple(prefixes)
        self._t: list[float] = []
        self._lo: dict[str, list[float]] = {}
        self._hi: dict[str, list[float]] = {}

    def add(self, t: float, values: Mapping[str, float]) -> None:
        lo: dict[str, float] = {}
        hi: dict[str, float] = {}
        for path, value in values.items():
            if not (path.startswith(self._prefixes) and np.isfinite(value)):
                continue
            plot = path.rsplit("/", 1)[0]
            lo[plot] = min(lo.get(plot, np.inf), value)
            hi[plot] = max(hi.get(plot, -np.inf), value)
        n = len(self._t)
        self._t.append(t)
        for plot in lo.keys() | self._lo.keys():
            # a plot first seen late (truth from some t on) is padded with "no value"
            for store, new, empty in ((self._lo, lo, np.inf), (self._hi, hi, -np.inf)):
                column = store.setdefault(plot, [empty] * n)
                column.append(new.get(plot, empty))

    def ranges(self) -> dict[str, tuple[float, float]]:
        """Plot origin -> (low, high) over the settled part of the run, with a margin;
        empty before any estimate."""
        if not self._t:
            return {}
        t = np.asarray(self._t)
        settled = t >= t[0] + (1.0 - SETTLED_FRACTION) * (t[-1] - t[0])
        out = {}
        for plot in self._lo:
            lo = float(np.min(np.asarray(self._lo[plot])[settled]))
            hi = float(np.max(np.asarray(self._hi[plot])[settled]))
            if not (np.isfinite(lo) and np.isfinite(hi)):
                continue
            pad = MARGIN * (hi - lo) if hi > lo else max(1.0, abs(hi))
            out[plot] = (lo - pad, hi + pad)
        return out
