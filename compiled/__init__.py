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

__all__ = ["ENABLED", "fields", "jit", "new_record", "record_dtype"]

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


def new_record(cls: type) -> np.ndarray:
    """A zeroed one-element record array of :func:`record_dtype`; kernels take the array
    and work on ``arr[0]`` in place (``arr[0].lat``).

    Compiled, it is a plain structured ndarray: numba types it on its fast path (an
    ``np.recarray`` argument costs ~7 us per call in the dispatcher's typeof). Without
    numba it is an ``np.recarray``, so that the same kernels, run by Python, have
    attribute access on ``arr[0]`` too. Python code outside the kernels reads and writes
    the fields through :func:`fields`.
    """
    arr = np.zeros(1, record_dtype(cls))
    return arr if ENABLED else arr.view(np.recarray)


def fields(arr: np.ndarray) -> Any:
    """Attribute access to the fields of a one-element record array, for Python code
    outside the kernels: ``f.lat`` is a float (assignable, written to ``arr``),
    ``f.C`` a view of the nested array (``f.C[:] = ...`` writes to ``arr``).

    (``np.record`` attribute access runs numpy's Python ``__getattribute__``, several us
    per field; this goes straight to the structured array's field views.)
    """
    cls = _FIELDS_CLASSES.get(arr.dtype)
    if cls is None:
        cls = _FIELDS_CLASSES[arr.dtype] = _fields_class(arr.dtype)
    return cls(np.asarray(arr).view(np.ndarray))


_FIELDS_CLASSES: dict[np.dtype, type] = {}


def _fields_class(dtype: np.dtype) -> type:
    ns: dict[str, Any] = {"__slots__": ("_a",), "__init__": _fields_init}
    for name in dtype.names or ():
        if dtype[name].shape:
            ns[name] = property(lambda self, n=name: self._a[n][0])
        else:
            ns[name] = property(lambda self, n=name: float(self._a[n][0]),
                                lambda self, value, n=name: self._a[n].__setitem__(0, value))
    return type("Fields", (), ns)


def _fields_init(self: Any, arr: np.ndarray) -> None:
    self._a = arr
