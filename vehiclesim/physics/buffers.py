"""Fresh output buffers for the compiled physics kernels, a block of them at a time.

Every physics step hands its kernels new structured buffers (the chassis state, the
wheels' outputs, the ray hits): the states it returns are views of them, and whoever
keeps a state keeps its values, so a buffer is never written twice. ``np.empty`` of the
nested structured dtypes costs 0.7-2.5 us a call, a tenth of a 400 Hz step's Python in
all; a view into a block allocated once per 256 steps costs 0.15 us and has the same
numba type (contiguous, same dtype and dimensions: no other compiled signature).
"""

from __future__ import annotations

import numpy as np


class FreshBuffers:
    """Uninitialised arrays of ``shape`` and ``dtype``, each one new memory, as
    ``np.empty(shape, dtype)`` gives: views of consecutive rows of a block of ``block``.
    A view keeps its whole block alive (``block`` times the memory of one buffer)."""

    __slots__ = ("_block", "_dtype", "_next", "_rows", "_shape")

    def __init__(self, dtype: np.dtype, shape: tuple[int, ...] = (), block: int = 256) -> None:
        self._dtype, self._shape, self._rows = np.dtype(dtype), tuple(shape), int(block)
        self._block = np.empty((0, *self._shape), self._dtype)
        self._next = 0

    def take(self) -> np.ndarray:
        """The next fresh buffer (its contents undefined, like ``np.empty``'s)."""
        if self._next == len(self._block):
            self._block = np.empty((self._rows, *self._shape), self._dtype)
            self._next = 0
        buf = self._block[self._next, ...]  # a view, also for shape (): a 0-d array
        self._next += 1
        return buf
