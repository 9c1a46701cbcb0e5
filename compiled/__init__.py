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

Numba's cache checks only the stamp of the file a function lives in, so a kernel that
inlines a function or a constant from another module would keep running the old compiled
code after that module changed. :func:`jit` therefore keys each module's cache on a
digest of its source and of every project module it imports (transitively): when the
digest differs from the one stored beside the cache, that module's cached kernels are
removed before numba looks for them.

``ALIGN_NUMBA=0`` in the environment (read at import) or a missing numba selects the
uncompiled path: the decorated functions then run as ordinary Python (the filter uses
its numpy reference functions instead of the loop kernels, see :mod:`align.kalman`).
Tests compare both paths.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this is the escape hatch
    numba = None

__all__ = ["ENABLED", "fields", "jit", "new_record", "record_dtype", "record_view"]

ENABLED: bool = numba is not None and os.environ.get("ALIGN_NUMBA", "1") != "0"
"""True when the kernels are compiled (numba importable and not switched off)."""

_F = TypeVar("_F", bound=Callable[..., object])


_ROOT = Path(__file__).resolve().parent.parent
_PACKAGES = ("align", "compiled", "vehiclesim")


def _module_file(name: str) -> Path | None:
    """The source file of the project module ``name`` (None: not one of ours)."""
    if name.split(".")[0] not in _PACKAGES:
        return None
    base = _ROOT.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


# every import statement's line, at any indentation (also in functions and under
# TYPE_CHECKING), the parenthesised names of a ``from`` across lines with it; a docstring
# line that reads like one only adds a module to the digest (a needless recompile at
# worst, never a stale kernel)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+([^\n#]+)", re.MULTILINE)
_FROM_IMPORT = re.compile(
    r"^[ \t]*from[ \t]+([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]+)", re.MULTILINE
)


@functools.cache
def _imported_modules(path: Path) -> tuple[str, ...]:
    """Names of the project modules a source file imports (``from a import b`` may name a
    module b or a name in a: both are tried). A scan of the text, not of its syntax
    tree, which found every module the tree names on every project file (a test checks
    it): the 106 files in 0.04 s against 0.27 s, ``import vehiclesim.pipeline`` 0.83 ->
    0.66 s."""
    text = path.read_text(encoding="utf-8")
    names = [
        part.split()[0]
        for m in _IMPORT.finditer(text)
        for part in m.group(1).split(",")
        if part.strip()
    ]
    for m in _FROM_IMPORT.finditer(text):
        module = m.group(1)
        names.append(module)
        body = re.sub(r"#[^\n]*", "", m.group(2)).strip("() \t\n")
        names += [f"{module}.{part.split()[0]}" for part in body.split(",") if part.strip()]
    return tuple(n for n in names if _module_file(n) is not None)


@functools.cache
def source_digest(path: Path) -> str:
    """SHA-256 over the source of ``path`` and of every project module it imports,
    transitively: what a compiled kernel of that file may have inlined."""
    seen: dict[Path, bytes] = {}
    todo = [path]
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen[p] = p.read_bytes()
        todo += [f for f in map(_module_file, _imported_modules(p)) if f is not None]
    h = hashlib.sha256()
    for p in sorted(seen):
        h.update(str(p.relative_to(_ROOT)).encode() + b"\0" + seen[p])
    return h.hexdigest()


def _cache_dir(fn: Callable[..., object], py_file: Path) -> Path | None:
    from numba.core.caching import CacheImpl

    for locator_class in CacheImpl._locator_classes:
        locator = locator_class.from_function(fn, str(py_file))
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


@functools.cache
def _drop_stale_cache(module: str) -> None:
    """Remove the cached kernels of ``module`` when its digest changed (once a process)."""
    py_file = getattr(sys.modules.get(module), "__file__", None)
    if py_file is None or _module_file(module) is None:
        return
    path = Path(py_file).resolve()
    cache = _cache_dir(lambda: None, path)
    if cache is None:
        return
    stamp = cache / f"{path.stem}.sources.sha256"
    digest = source_digest(path)
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    for old in cache.glob(f"{path.stem}.*.nb[ic]"):
        old.unlink(missing_ok=True)
    try:
        cache.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only cache: numba then compiles in memory every run
        pass


def jit(fn: _F) -> _F:
    """``numba.njit(cache=True)`` when :data:`ENABLED`, else ``fn`` itself."""
    if ENABLED:
        _drop_stale_cache(fn.__module__)
        return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
    return fn


def record_dtype(cls: type) -> np.dtype:
    """The float64 structured dtype of a dataclass, one field per dataclass field.

    A field's ``metadata["shape"]`` (e.g. ``(9,)``) makes it a nested array; without it
    the field is a scalar. Kernels read and write the fields by name (``rec.lat``,
    ``rec.C[i]``), numba compiles them as record accesses (no index families).
    """
    return np.dtype(
        [(f.name, np.float64, f.metadata.get("shape", ())) for f in dataclasses.fields(cls)]
    )


def record_view(cls: type) -> np.dtype:
    """:func:`record_dtype` as an ``np.record`` dtype: ``arr.view(record_view(cls))[0]``
    of a float64 storage array (:func:`new_record`) is the record, with attribute
    access (``rec.lat``, ``rec.C[i]``) in numba and in Python alike."""
    return np.dtype((np.record, record_dtype(cls)))


def new_record(cls: type) -> np.ndarray:
    """Zeroed float64 storage for one record of :func:`record_dtype`.

    Kernels take this plain float64 array and view it as the record inside,
    ``s = state.view(_SINS)[0]`` with ``_SINS = record_view(cls)`` a module constant:
    numba's dispatcher types a float64 array on its fast path, whereas a structured
    array argument costs it ~2 us per call per argument (a fingerprint of the dtype),
    more than the kernels themselves. Python code outside the kernels reads and writes
    the fields through :func:`fields`.
    """
    return np.zeros(record_dtype(cls).itemsize // 8)


def fields(arr: np.ndarray, cls: type) -> Any:
    """Attribute access to the fields of a record's storage (:func:`new_record`), for
    Python code outside the kernels: ``f.lat`` is a float (assignable, written to
    ``arr``), ``f.C`` a view of the nested array (``f.C[:] = ...`` writes to ``arr``).

    (``np.record`` attribute access runs numpy's Python ``__getattribute__``, several us
    per field; this goes straight to the structured array's field views.)
    """
    dtype = record_dtype(cls)
    fields_cls = _FIELDS_CLASSES.get(dtype)
    if fields_cls is None:
        fields_cls = _FIELDS_CLASSES[dtype] = _fields_class(dtype)
    return fields_cls(arr.view(dtype))


_FIELDS_CLASSES: dict[np.dtype, type] = {}


def _fields_class(dtype: np.dtype) -> type:
    ns: dict[str, Any] = {"__slots__": ("_a",), "__init__": _fields_init}
    for name in dtype.names or ():
        if dtype[name].shape:
            ns[name] = property(lambda self, n=name: self._a[n][0])
        else:
            ns[name] = property(
                lambda self, n=name: float(self._a[n][0]),
                lambda self, value, n=name: self._a[n].__setitem__(0, value),
            )
    return type("Fields", (), ns)


def _fields_init(self: Any, arr: np.ndarray) -> None:
    self._a = arr
