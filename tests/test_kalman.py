"""Kalman steps: Joseph form, equivalence with batch least squares, chi-square gating."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from align import kalman
from align.kalman import chi2_cdf, chi2_quantile, correct, predict


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("p", [0.9, 0.99, 0.9999, 0.999999])
def test_chi2_quantile_matches_scipy(dof: int, p: float) -> None:
    # bisection stops at 1e-10 relative; 1e-8 leaves room for the CDF's rounding
    assert chi2_quantile(p, dof) == pytest.approx(stats.chi2.ppf(p, dof), rel=1e-8)
    x = stats.chi2.ppf(p, dof)
    assert chi2_cdf(x, dof) == pytest.approx(p, abs=1e-12)


def test_kalman_equals_batch_least_squares() -> None:
    """A static linear problem: sequential updates = weighted least squares with prior."""
    rng = np.random.default_rng(1)
    n, m, k = 4, 2, 30
    x_true = rng.normal(size=n)
    P0 = np.diag([4.0, 1.0, 9.0, 0.25])
    x0 = x_true + rng.normal(size=n) * np.sqrt(np.diag(P0))
    R = np.diag([0.1, 0.3])
    x, P = x0.copy(), P0.copy()
    Hs, zs = [], []
    for _ in range(k):
        H = rng.normal(size=(m, n))
        z = H @ x_true + rng.normal(size=m) * np.sqrt(np.diag(R))
        x, P = predict(x, P, np.eye(n), np.zeros((n, n)))
        res = correct(x, P, z, H, R)
        assert res.accepted
        x, P = res.x, res.P
        Hs.append(H)
        zs.append(z)
    Hb = np.vstack(Hs)
    zb = np.concatenate(zs)
    Wi = np.kron(np.eye(k), np.linalg.inv(R))
    info = np.linalg.inv(P0) + Hb.T @ Wi @ Hb
    x_ls = np.linalg.solve(info, np.linalg.inv(P0) @ x0 + Hb.T @ Wi @ zb)
    # both are exact algebra on well-conditioned matrices: agreement to rounding
    np.testing.assert_allclose(x, x_ls, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(P, np.linalg.inv(info), rtol=1e-9, atol=1e-12)


def test_joseph_keeps_P_symmetric_positive_definite() -> None:
    """Very precise measurements on a badly scaled P (the situation of the 26-state filter)."""
    rng = np.random.default_rng(2)
    n = 25
    scales = np.logspace(-9, 2, n)
    A = rng.normal(size=(n, n))
    P = (A @ A.T + n * np.eye(n)) * np.outer(scales, scales)
    x = np.zeros(n)
    for _ in range(200):
        H = rng.normal(size=(3, n)) / scales
        R = np.eye(3) * 1e-12
        res = correct(x, P, H @ rng.normal(size=n) * 0.0, H, R)
        P = res.P
        assert np.array_equal(P, P.T)
        np.linalg.cholesky(P)  # raises if not positive definite


def test_gating_rejects_10_sigma_outlier() -> None:
    P = np.eye(2)
    H = np.array([[1.0, 0.0]])
    R = np.array([[1.0]])
    gate = chi2_quantile(0.9999, 1)
    S_sigma = np.sqrt(2.0)  # sqrt(H P H^T + R)
    res = correct(np.zeros(2), P, np.array([10.0 * S_sigma]), H, R, gate=gate)
    assert not res.accepted
    assert res.nis == pytest.approx(100.0)
    np.testing.assert_array_equal(res.P, P)
    ok = correct(np.zeros(2), P, np.array([1.0 * S_sigma]), H, R, gate=gate)
    assert ok.accepted
    assert ok.whitened[0] == pytest.approx(1.0)


def test_compiled_kernels_match_the_numpy_reference() -> None:
    """The compiled backend (numba loops) against discretize + Phi P Phi^T + Qd and correct."""
    from align import kalman
    from align.error_model import discretize

    if not kalman.COMPILED:
        pytest.skip("numba switched off")
    rng = np.random.default_rng(7)
    n = 25
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    F = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.2) * 1e-2  # sparse, like F
    G = rng.normal(size=(n, 8)) * (rng.random((n, 8)) < 0.3)
    GQGt = G @ G.T
    work = np.zeros((4, n, n))
    Phi, Qd = discretize(F, GQGt, 0.1)
    ref = Phi @ P @ Phi.T + Qd
    P1 = P.copy()
    kalman.predict_covariance(P1, F, GQGt, 0.1, work)
    # only summation order differs: a few ulp of the largest element
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(P1, ref, rtol=0, atol=1e-14 * scale)
    for m in (1, 2, 3):
        x = rng.normal(size=n)
        z = rng.normal(size=m)
        H = rng.normal(size=(m, n))
        R = np.eye(m) * 0.3
        res = correct(x, P, z, H, R, gate=1e9)
        x1, P2 = x.copy(), P.copy()
        nis, status = kalman.joseph_correct(x1, P2, z, H, R, 1e9, work)
        assert status == 0
        assert nis == pytest.approx(res.nis, rel=1e-12)
        np.testing.assert_allclose(x1, res.x, rtol=0, atol=1e-12 * np.max(np.abs(res.x)))
        np.testing.assert_allclose(P2, res.P, rtol=0, atol=1e-12 * np.max(np.abs(res.P)))
        # a gate below the NIS rejects and leaves x, P untouched
        x2, P3 = x.copy(), P.copy()
        assert kalman.joseph_correct(x2, P3, z, H, R, 0.5 * res.nis, work)[1] == 1
        assert np.array_equal(x2, x) and np.array_equal(P3, P)
    # G diag(q) G^T of the sparse-G kernel against numpy (sums of at most 8 products)
    q = rng.random(8)
    out = np.empty((n, n))
    kalman.noise_covariance(G, q, out)
    ref_q = G @ np.diag(q) @ G.T
    np.testing.assert_allclose(out, ref_q, rtol=0, atol=1e-14 * np.max(np.abs(ref_q)))
    # an indefinite innovation covariance is reported, not used
    bad = -np.eye(1) * 1e6
    assert kalman.joseph_correct(x.copy(), P.copy(), z[:1], H[:1], bad, -1.0, work)[1] == 2


@pytest.mark.parametrize("backend", [True, False])
def test_one_interface_both_backends(backend: bool, monkeypatch) -> None:
    """covariance_predict / joseph_update pick the backend inside: the same results (to
    summation order) whichever is selected, and the same status codes."""
    from align import kalman
    from align.error_model import discretize

    if backend and not kalman.COMPILED:
        pytest.skip("numba switched off")
    monkeypatch.setattr(kalman, "COMPILED", backend)
    rng = np.random.default_rng(11)
    n = 25
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    F = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.2) * 1e-2
    G = rng.normal(size=(n, 8)) * (rng.random((n, 8)) < 0.3)
    q = rng.random(8)
    work, GQGt = np.zeros((4, n, n)), np.zeros((n, n))
    Phi, Qd = discretize(F, G @ np.diag(q) @ G.T, 0.1)
    ref = Phi @ P @ Phi.T + Qd
    P1 = kalman.covariance_predict(P.copy(), F, G, q, 0.1, work, GQGt)
    np.testing.assert_allclose(P1, ref, rtol=0, atol=1e-14 * np.max(np.abs(ref)))
    x = rng.normal(size=n)
    H = rng.normal(size=(2, n))
    z = rng.normal(size=2)
    R = np.eye(2) * 0.3
    res = correct(x, P1, z, H, R, gate=1e9)
    x2, P2, nis, status = kalman.joseph_update(x.copy(), P1.copy(), z, H, R, 1e9, work)
    assert status == 0 and nis == pytest.approx(res.nis, rel=1e-12)
    np.testing.assert_allclose(x2, res.x, rtol=0, atol=1e-12 * np.max(np.abs(res.x)))
    np.testing.assert_allclose(P2, res.P, rtol=0, atol=1e-12 * np.max(np.abs(res.P)))
    x3, P3, _, status = kalman.joseph_update(x.copy(), P1.copy(), z, H, R, 0.5 * res.nis, work)
    assert status == 1 and np.array_equal(x3, x) and np.array_equal(P3, P1)
    assert (
        kalman.joseph_update(x.copy(), P1.copy(), z[:1], H[:1], -np.eye(1) * 1e6, None, work)[3]
        == 2
    )


def test_widening_puts_each_short_innovation_component_at_one_sigma() -> None:
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    H_v = 1.02 * Q[:2]  # the constraint's rows: vehicle axes in n, times 1 + dK
    A = rng.normal(size=(3, 3))
    P_v = 1e-6 * (A @ A.T + np.eye(3))
    R = np.diag([0.02**2, 0.05**2])
    S = H_v @ P_v @ H_v.T + R
    nu = np.array([0.15, 0.01])  # lateral far outside its sigma, vertical inside
    dP = kalman.widening_for_innovation(nu, S, H_v)
    assert np.all(np.linalg.eigvalsh(dP) >= -1e-18)
    S_new = H_v @ (P_v + dP) @ H_v.T + R
    np.testing.assert_allclose(S_new[0, 0], nu[0] ** 2, rtol=1e-12)
    np.testing.assert_allclose(S_new[1, 1], S[1, 1], rtol=1e-12)
    assert np.allclose(kalman.widening_for_innovation(np.array([0.0, 0.0]), S, H_v), 0.0)
