"""Linear Kalman filter steps as pure functions ``(x, P) -> (x, P)``.

The correction uses the Joseph form with a Cholesky factor of the innovation covariance
S (never ``inv(S)``) and reports the whitened innovation and the normalised innovation
squared (NIS), on which the chi-square gate acts. Chi-square quantiles are computed
here with the exact integer-dof CDF and bisection, so scipy is not needed at runtime.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


def symmetrize(P: np.ndarray) -> np.ndarray:
    """``(P + P^T) / 2``: removes the rounding asymmetry that grows into indefiniteness."""
    return 0.5 * (P + P.T)


def predict(
    x: np.ndarray, P: np.ndarray, Phi: np.ndarray, Qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Time update ``x = Phi x``, ``P = Phi P Phi^T + Qd``; shapes (n,), (n, n)."""
    return Phi @ x, symmetrize(Phi @ P @ Phi.T + Qd)


@dataclass(frozen=True, slots=True)
class Correction:
    """Result of one measurement update.

    x, P        : state (n,) and covariance (n, n) after the update (unchanged if rejected)
    innovation  : z - H x before the update, (m,)
    whitened    : L^-1 innovation with S = L L^T, (m,); unit variance if the model is right
    nis         : normalised innovation squared, |whitened|^2
    accepted    : False when the gate rejected the measurement
    """

    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    whitened: np.ndarray
    nis: float
    accepted: bool


def _forward_substitution(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L y = b`` for lower-triangular L; b is (m,) or (m, k). m <= 6 here."""
    y = np.array(b, dtype=float, copy=True)
    m = L.shape[0]
    for i in range(m):
        if i:
            y[i] -= L[i, :i] @ y[:i]
        y[i] /= L[i, i]
    return y


def correct(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    gate: float | None = None,
) -> Correction:
    """Measurement update in Joseph form, with optional chi-square gating.

    z (m,), H (m, n), R (m, m). ``gate`` is the NIS threshold (e.g. from
    :func:`chi2_quantile`); above it the measurement is rejected and x, P are returned
    unchanged. The Joseph form ``(I-KH) P (I-KH)^T + K R K^T`` keeps P symmetric positive
    definite even with the rounding of a 25-state filter fed very precise measurements.
    """
    innovation = z - H @ x
    PHt = P @ H.T
    S = symmetrize(H @ PHt + R)
    L = np.linalg.cholesky(S)
    whitened = _forward_substitution(L, innovation)
    nis = float(whitened @ whitened)
    if gate is not None and not nis <= gate:  # also rejects NaN
        return Correction(x, P, innovation, whitened, nis, False)
    # K = P H^T S^-1 = (L^-T L^-1 H P)^T, by two triangular solves.
    A = _forward_substitution(L, PHt.T)  # L^-1 H P, (m, n)
    B = np.linalg.solve(L.T, A)  # S^-1 H P
    K = B.T
    x_new = x + K @ innovation
    IKH = np.eye(P.shape[0]) - K @ H
    P_new = symmetrize(IKH @ P @ IKH.T + K @ R @ K.T)
    return Correction(x_new, P_new, innovation, whitened, nis, True)


# --- chi-square quantiles without scipy -------------------------------------------------


def chi2_cdf(x: float, dof: int) -> float:
    """CDF of the chi-square distribution with integer ``dof`` >= 1 at ``x``.

    Regularised lower incomplete gamma P(k/2, x/2) by the exact recursions
    P(a+1, y) = P(a, y) - y^a e^-y / Gamma(a+1), started from P(1, y) = 1 - e^-y
    (even dof) or P(1/2, y) = erf(sqrt y) (odd dof).
    """
    if dof < 1:
        raise ValueError("dof must be >= 1")
    if x <= 0.0:
        return 0.0
    y = 0.5 * x
    if dof % 2 == 0:
        a, p = 1.0, -math.expm1(-y)
    else:
        a, p = 0.5, math.erf(math.sqrt(y))
    while a < 0.5 * dof - 1e-12:
        p -= math.exp(a * math.log(y) - y - math.lgamma(a + 1.0))
        a += 1.0
    return min(max(p, 0.0), 1.0)


@lru_cache(maxsize=256)
def chi2_quantile(probability: float, dof: int) -> float:
    """Inverse of :func:`chi2_cdf` by bisection (to 1e-10 relative); cached."""
    if not 0.0 < probability < 1.0:
        raise ValueError("probability must be in (0, 1)")
    lo, hi = 0.0, max(1.0, 2.0 * dof)
    while chi2_cdf(hi, dof) < probability:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < probability:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-10 * hi:
            break
    return 0.5 * (lo + hi)
