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

import dataclasses
import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this is the escape hatch
    numba = None

__all__ = ["ENABLED", "jit", "new_record", "record_dtype"]

ENABLED: bool = numba is not None and os.environ.get("ALIGN_NUMBA", "1") != "0"
"""True when the kernels are compiled (numba importable and not switched off)."""

_F = TypeVar("_F", bound=Callable[..., object])


def jit(fn: _F) -> _F:
    """``numba.njit(cache=True)`` when :data:`ENABLED`, else ``fn`` itself."""
    if ENABLED:
        return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
    return fn


def record_dtype(cls: type) -> np.dtype:
    """The float64 structured dtype of a dataclass, one field per dataclass field.

    A field's ``metadata["shape"]`` (e.g. ``(9,)``) makes it a nested array; without it
    the field is a scalar. Kernels read and write the fields by name (``rec.lat``,
    ``rec.C[i]``), numba compiles them as record accesses (no index families).
    """
    return np.dtype([(f.name, np.float64, f.metadata.get("shape", ()))
                     for f in dataclasses.fields(cls)])


def new_record(cls: type) -> Any:
    """A zeroed one-element record array of :func:`record_dtype` (``np.recarray``: its
    element has attribute access in Python as in numba). Kernels take the array and
    work on ``arr[0]`` in place."""
    return np.zeros(1, record_dtype(cls)).view(np.recarray)
