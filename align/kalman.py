"""Linear Kalman filter steps as pure functions ``(x, P) -> (x, P)``.

The correction uses the Joseph form with a Cholesky factor of the innovation covariance
S (never ``inv(S)``) and reports the whitened innovation and the normalised innovation
squared (NIS), on which the chi-square gate acts. Chi-square quantiles are computed
here with the exact integer-dof CDF and bisection, so scipy is not needed at runtime.

The filter's time and measurement updates have two backends behind one interface,
:func:`covariance_predict` and :func:`joseph_update`: compiled loop kernels
(:func:`predict_covariance`, :func:`noise_covariance`, :func:`joseph_correct`; numba,
in place, exploiting the sparsity of the 26-state model) and the numpy reference
(:func:`align.error_model.discretize`, :func:`correct`). :data:`COMPILED` picks one at
call time; it follows :data:`compiled.ENABLED` (``ALIGN_NUMBA=0`` selects the
reference). Tests run both and compare.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import compiled
from compiled import jit

COMPILED: bool = compiled.ENABLED
"""Backend of :func:`covariance_predict` and :func:`joseph_update`: the loop kernels when
True (needs numba), the numpy reference when False (tests may switch it)."""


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
    definite even with the rounding of a 26-state filter fed very precise measurements.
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


# --- the compiled backend: dense loop kernels (used when COMPILED) ----------------------
# References: align.error_model.discretize + Phi P Phi^T + Qd, and correct above.
# F, Phi and G Q G^T are sparse (a 26-state model of coupled 3x3 blocks): the products
# skip zero left factors, which leaves the sums, in order, those of a dense loop.


@jit
def _matmul_sparse_left(A, B, out):  # type: ignore[no-untyped-def]
    """``out = A @ B`` (all float64 2-D), skipping the zeros of A."""
    n, m = A.shape
    p = B.shape[1]
    for i in range(n):
        for j in range(p):
            out[i, j] = 0.0
        for k in range(m):
            a = A[i, k]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * B[k, j]


@jit
def predict_covariance(P, F, GQGt, dt, work):  # type: ignore[no-untyped-def]
    """P <- Phi P Phi^T + Qd in place, with ``Phi, Qd = discretize(F, GQGt, dt)``.

    P, F, GQGt (n, n); work (4, n, n) scratch. Phi = I + F dt + (F dt)^2 / 2, Qd =
    dt/2 (Phi GQGt Phi^T + GQGt) symmetrized; Phi X Phi^T is formed as
    ``Phi (Phi X)^T`` (X symmetric), two products with the sparse Phi on the left.
    """
    n = P.shape[0]
    Fdt, Phi, T, U = work[0], work[1], work[2], work[3]
    for i in range(n):
        for j in range(n):
            Fdt[i, j] = F[i, j] * dt
    _matmul_sparse_left(Fdt, Fdt, T)
    for i in range(n):
        for j in range(n):
            Phi[i, j] = Fdt[i, j] + 0.5 * T[i, j]
        Phi[i, i] += 1.0
    # Qd, into U (Fdt is free now)
    _matmul_sparse_left(Phi, GQGt, T)
    _matmul_sparse_left(Phi, T.T, Fdt)
    for i in range(n):
        for j in range(n):
            U[i, j] = 0.5 * dt * (Fdt[i, j] + GQGt[i, j])
    for i in range(n):
        for j in range(i + 1, n):
            q = 0.5 * (U[i, j] + U[j, i])
            U[i, j] = q
            U[j, i] = q
    _matmul_sparse_left(Phi, P, T)
    _matmul_sparse_left(Phi, T.T, Fdt)
    for i in range(n):
        for j in range(n):
            P[i, j] = Fdt[i, j] + U[i, j]


@jit
def noise_covariance(G, q, out):  # type: ignore[no-untyped-def]
    """``out = G diag(q) G^T`` (n, n) for G (n, k), q (k,), skipping the zeros of G."""
    n, k = G.shape
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
    for c in range(k):
        for i in range(n):
            gi = G[i, c] * q[c]
            if gi != 0.0:
                for j in range(n):
                    out[i, j] += gi * G[j, c]


@jit
def joseph_correct(x, P, z, H, R, gate, work):  # type: ignore[no-untyped-def]  # noqa: C901
    """Gated Joseph-form update of x (n,), P (n, n) in place; see :func:`correct`.

    z (m,), H (m, n), R (m, m), gate: NIS threshold (< 0: no gate); work (2, n, n)
    scratch. Returns ``(nis, status)``: 0 accepted, 1 rejected by the gate (x, P
    untouched), 2 innovation covariance not positive definite (untouched, nis NaN).
    ``(I - K H) P (I - K H)^T`` is evaluated as ``A = P - K (H P)``,
    ``A - (A H^T) K^T``: the same product, at O(n^2 m) instead of O(n^3). The rows of H
    are sparse (a few 3x3 blocks): products with H run over its non-zeros only.
    """
    m, n = H.shape
    HP = np.zeros((m, n))  # = (P H^T)^T, P symmetric; rows contiguous
    for r in range(m):
        for k in range(n):
            h = H[r, k]
            if h != 0.0:
                for j in range(n):
                    HP[r, j] += h * P[k, j]
    S = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            s = R[r, c]
            for k in range(n):
                h = H[r, k]
                if h != 0.0:
                    s += h * HP[c, k]
            S[r, c] = s
    for r in range(m):
        for c in range(r + 1, m):
            s = 0.5 * (S[r, c] + S[c, r])
            S[r, c] = s
            S[c, r] = s
    # Cholesky S = L L^T
    L = np.zeros((m, m))
    for r in range(m):
        for c in range(r + 1):
            s = S[r, c]
            for k in range(c):
                s -= L[r, k] * L[c, k]
            if r == c:
                if not s > 0.0:
                    return np.nan, 2
                L[r, r] = np.sqrt(s)
            else:
                L[r, c] = s / L[c, c]
    innov = np.empty(m)
    for r in range(m):
        s = z[r]
        for k in range(n):
            s -= H[r, k] * x[k]
        innov[r] = s
    w = np.empty(m)
    for r in range(m):
        s = innov[r]
        for k in range(r):
            s -= L[r, k] * w[k]
        w[r] = s / L[r, r]
    nis = 0.0
    for r in range(m):
        nis += w[r] * w[r]
    if gate >= 0.0 and not nis <= gate:
        return nis, 1
    # K = P H^T S^-1, row by row: solve L L^T k = (H P)[:, i]
    K = np.empty((n, m))
    y = np.empty(m)
    for i in range(n):
        for r in range(m):
            s = HP[r, i]
            for k in range(r):
                s -= L[r, k] * y[k]
            y[r] = s / L[r, r]
        for r in range(m - 1, -1, -1):
            s = y[r]
            for k in range(r + 1, m):
                s -= L[k, r] * K[i, k]
            K[i, r] = s / L[r, r]
    for i in range(n):
        s = 0.0
        for r in range(m):
            s += K[i, r] * innov[r]
        x[i] += s
    A, B = work[0], work[1]
    for i in range(n):  # A = P - K (H P)
        for j in range(n):
            A[i, j] = P[i, j]
        for r in range(m):
            kr = K[i, r]
            for j in range(n):
                A[i, j] -= kr * HP[r, j]
    AHt = np.zeros((n, m))
    for r in range(m):
        for k in range(n):
            h = H[r, k]
            if h != 0.0:
                for i in range(n):
                    AHt[i, r] += A[i, k] * h
    KR = np.zeros((n, m))
    for i in range(n):
        for r in range(m):
            s = 0.0
            for c in range(m):
                s += K[i, c] * R[c, r]
            KR[i, r] = s
    for i in range(n):  # B = A - (A H^T) K^T + K R K^T
        for j in range(n):
            s = A[i, j]
            for r in range(m):
                s += (KR[i, r] - AHt[i, r]) * K[j, r]
            B[i, j] = s
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.5 * (B[i, j] + B[j, i])
    return nis, 0


# --- the interface: one call, the backend picked inside --------------------------------


def covariance_predict(
    P: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    q: np.ndarray,
    dt: float,
    work: np.ndarray,
    GQGt: np.ndarray,
) -> np.ndarray:
    """Time update of the covariance, ``P <- Phi P Phi^T + Qd``; returns the new P.

    F (n, n) continuous system matrix, G (n, k) noise input, q (k,) the diagonal of the
    noise PSD Q, dt s. ``Phi, Qd = discretize(F, G diag(q) G^T, dt)``
    (:func:`align.error_model.discretize`). work (4, n, n) and GQGt (n, n) are scratch.
    Compiled: P is updated in place and returned; reference: a new array.
    """
    if COMPILED:
        noise_covariance(G, q, GQGt)
        predict_covariance(P, F, GQGt, dt, work)
        return P
    from align.error_model import discretize  # the model module imports this one

    Phi, Qd = discretize(F, G @ np.diag(q) @ G.T, dt)
    return Phi @ P @ Phi.T + Qd


def joseph_update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    gate: float | None,
    work: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Gated Joseph-form measurement update (see :func:`correct`).

    Returns ``(x, P, nis, status)``; status 0 accepted, 1 rejected by the gate (x, P
    unchanged), 2 innovation covariance not positive definite (unchanged, nis NaN).
    work (2+, n, n) scratch. Compiled: x and P are updated in place and returned;
    reference: new arrays when accepted.
    """
    if COMPILED:
        nis, status = joseph_correct(x, P, z, H, R, -1.0 if gate is None else gate, work)
        return x, P, nis, status
    try:
        res = correct(x, P, z, H, R, gate=gate)
    except np.linalg.LinAlgError:
        return x, P, math.nan, 2
    return res.x, res.P, res.nis, 0 if res.accepted else 1


def widening_for_innovation(nu: np.ndarray, S: np.ndarray, H_v: np.ndarray) -> np.ndarray:
    """The covariance (n_v, n_v) to add to the states of ``H_v`` (k, n_v) so that each
    component of the innovation ``nu`` (k,) sits at one sigma of its innovation
    covariance ``S`` (k, k): ``H_v^+ diag(max(nu^2 - diag S, 0)) H_v^+T``. What a filter
    that has refuted its own confidence in those states adds to them."""
    short = np.maximum(np.square(nu) - np.diag(S), 0.0)
    Hp = np.linalg.pinv(H_v)
    return (Hp * short) @ Hp.T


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
