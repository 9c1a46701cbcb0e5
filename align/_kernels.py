"""Deprecated alias of :mod:`compiled` (the numba switch), kept for old imports.

The filter's loop kernels moved to :mod:`align.kalman` (behind
:func:`align.kalman.covariance_predict` and :func:`align.kalman.joseph_update`); the
switch ``jit`` / ``ENABLED`` is :mod:`compiled`. Import those; nothing in ``align``
imports this module.
"""

from __future__ import annotations

from compiled import ENABLED, jit

__all__ = ["ENABLED", "jit"]
