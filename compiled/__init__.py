"""The numba compilation switch shared by ``align`` and ``vehiclesim``.

Per-sample kernels on both sides (the navigator and filter in :mod:`align`, the vehicle,
driver, route and terrain maths in :mod:`vehiclesim`) are plain-float / explicit-loop
Python that numba compiles (``cache=True``: compiled once per machine into
``__pycache__``). Calling numpy on 3-vectors costs microseconds per call in overhead
alone, which the 100,000 IMU samples/s target cannot afford; compiled, the same code runs
at C speed.

The switch lives in this neutral top-level package, not inside :mod:`align`: the
simulator uses it too, and neither side should import the other's private modules for a
decorator. ``align`` never imports pybullet or ``vehiclesim``; this package imports
neither ``align`` nor ``vehiclesim``.

``ALIGN_NUMBA=0`` in the environment (read at import) or a missing numba selects the
uncompiled path: the decorated functions then run as ordinary Python (the filter uses
its numpy reference functions instead of the loop kernels, see :mod:`align.kalman`).
Tests compare both paths.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this is the escape hatch
    numba = None

__all__ = ["ENABLED", "jit"]

ENABLED: bool = numba is not None and os.environ.get("ALIGN_NUMBA", "1") != "0"
"""True when the kernels are compiled (numba importable and not switched off)."""

_F = TypeVar("_F", bound=Callable[..., object])


def jit(fn: _F) -> _F:
    """``numba.njit(cache=True)`` when :data:`ENABLED`, else ``fn`` itself."""
    if ENABLED:
        return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
    return fn
