"""The compilation switch for the per-sample and per-update kernels.

The navigation and filter kernels are plain-float / explicit-loop Python that numba
compiles (``cache=True``: compiled once per machine into ``__pycache__``). Calling numpy
on 3-vectors and 25x25 matrices costs microseconds per call in overhead alone, which the
100,000 IMU samples/s target cannot afford; compiled, the same code runs at C speed.

``ALIGN_NUMBA=0`` in the environment (read at import) or a missing numba selects the
uncompiled path: the float kernels then run as ordinary Python, and the filter uses the
numpy reference functions (:func:`align.error_model.discretize`,
:func:`align.kalman.correct`) instead of the loop kernels. Tests compare both paths.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this is the escape hatch
    numba = None

ENABLED: bool = numba is not None and os.environ.get("ALIGN_NUMBA", "1") != "0"
"""True when the kernels are compiled (numba importable and not switched off)."""

_F = TypeVar("_F", bound=Callable[..., object])


def jit(fn: _F) -> _F:
    """``numba.njit(cache=True)`` when :data:`ENABLED`, else ``fn`` itself."""
    if ENABLED:
        return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
    return fn
