"""The filter's dense loop kernels (the compilation switch itself is :mod:`compiled`).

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

import numpy as np

from compiled import ENABLED, jit

__all__ = ["ENABLED", "jit", "joseph_correct", "noise_covariance", "predict_covariance"]


# --- the filter's dense kernels (explicit loops; used only when ENABLED) ----------------
# References: align.error_model.discretize + Phi P Phi^T + Qd, and align.kalman.correct.
# F, Phi and G Q G^T are sparse (a 25-state model of coupled 3x3 blocks): the products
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
def joseph_correct(x, P, z, H, R, gate, work):  # type: ignore[no-untyped-def]
    """Gated Joseph-form update of x (n,), P (n, n) in place; see align.kalman.correct.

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
