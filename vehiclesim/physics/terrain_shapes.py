"""The closed-form pieces the terrain is built of (numpy only): plane-wave sums
(:class:`Waves`: the roughness and the hills), the unit ramp's integral (the grades'
vertical curves), C1 smooth steps and boxes (the road's weight, the friction patches),
the surface normal from a height gradient, and the compiled nearest-point search the
route projection starts from. Heights and distances in m, wave vectors in rad/m;
:mod:`vehiclesim.physics.terrain` combines them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from compiled import jit


@jit
def nearest_point(xy, pts):  # type: ignore[no-untyped-def]
    """Index (k,) of the nearest of pts (m, 2) to each of xy (k, 2) (the first of equal
    distances, as numpy's argmin)."""
    idx = np.empty(xy.shape[0], np.int64)
    for j in range(xy.shape[0]):
        best = np.inf
        for i in range(pts.shape[0]):
            dx = xy[j, 0] - pts[i, 0]
            dy = xy[j, 1] - pts[i, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
                idx[j] = i
    return idx


@dataclass(frozen=True, slots=True)
class Waves:
    """A sum of plane waves ``sum_i A_i cos(k_i . xy + phase_i)``.

    k_xy : (n, 2) wave vectors, rad/m; amp : (n,) m; phase : (n,) rad.
    """

    k_xy: np.ndarray
    amp: np.ndarray
    phase: np.ndarray

    @staticmethod
    def random(
        rng: np.random.Generator,
        n: int,
        lambda_min: float,
        lambda_max: float,
        rms: float,
        amp_exponent: float,
    ) -> Waves:
        """Seeded waves with wavelengths log-spaced (jittered) in [lambda_min, lambda_max],
        isotropic directions, amplitude ~ lambda**amp_exponent scaled to the given rms."""
        edges = np.geomspace(lambda_min, lambda_max, n + 1)
        lam = edges[:-1] * (edges[1:] / edges[:-1]) ** rng.uniform(0.0, 1.0, n)
        direction = rng.uniform(0.0, 2.0 * np.pi, n)
        phase = rng.uniform(0.0, 2.0 * np.pi, n)
        k = 2.0 * np.pi / lam
        k_xy = np.column_stack((k * np.cos(direction), k * np.sin(direction)))
        amp = lam**amp_exponent
        amp *= rms / math.sqrt(0.5 * float(amp @ amp))
        return Waves(k_xy, amp, phase)

    def eval(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height (k,) and gradient (k, 2) at xy (k, 2)."""
        ph = xy @ self.k_xy.T + self.phase
        z = np.cos(ph) @ self.amp
        grad = -(np.sin(ph) * self.amp) @ self.k_xy
        return z, grad


def ramp_integral(u: np.ndarray, width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integral R(u) and value r(u) of the unit ramp of ``width`` centred on u = 0.

    r rises linearly from 0 at u = -width/2 to 1 at +width/2; R(u) = int_-inf^u r.
    """
    # np.clip costs several microseconds on small arrays; minimum/maximum do not.
    v = np.minimum(np.maximum(u + 0.5 * width, 0.0), width)  # clipped to [0, width]
    r = v / width
    R = 0.5 * v * r + np.maximum(u - 0.5 * width, 0.0)
    return R, r


def smoothstep_down(x: np.ndarray, x0: float, x1: float) -> tuple[np.ndarray, np.ndarray]:
    """C1 weight 1 for x <= x0 falling to 0 at x >= x1, and its derivative d/dx."""
    t = np.minimum(np.maximum((x - x0) / (x1 - x0), 0.0), 1.0)
    w = 1.0 - t * t * (3.0 - 2.0 * t)
    dw = -6.0 * t * (1.0 - t) / (x1 - x0)
    return w, dw


def smooth_box(x: np.ndarray, lo: float, hi: float, ramp: float) -> np.ndarray:
    """1 inside [lo, hi], 0 outside, linear ramps of ``ramp`` centred on the edges."""
    a = np.minimum(np.maximum((x - lo) / ramp + 0.5, 0.0), 1.0)
    return a * np.minimum(np.maximum((hi - x) / ramp + 0.5, 0.0), 1.0)


def normal_from_gradient(grad: np.ndarray) -> np.ndarray:
    """Unit upward normal (k, 3) of a surface z(x, y) with gradient (k, 2)."""
    n = np.column_stack((-grad[:, 0], -grad[:, 1], np.ones(len(grad))))
    return n / np.linalg.norm(n, axis=1, keepdims=True)
