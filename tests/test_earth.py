"""WGS-84 Earth model against published values and an independent geodesy library."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from align import earth

# Published values of NIMA TR8350.2 are given to 10 significant digits.
G_TOL = 1e-9  # m/s^2: last printed digit of the published table
LATS_DEG = (-67.0, -30.0, 0.0, 12.5, 45.0, 60.0, 89.0)


def test_normal_gravity_published_values() -> None:
    assert earth.gravity(0.0, 0.0) == pytest.approx(9.7803253359, abs=G_TOL)
    assert earth.gravity(np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=G_TOL)
    assert earth.gravity(-np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=G_TOL)
    # TR8350.2 table 3-4: Somigliana's constant k and m = w^2 a^2 b / GM; k is derived
    # from g_e, g_p printed to 10 digits, so it only agrees to ~1e-11 (3e-11 m/s^2 in g)
    assert pytest.approx(0.00193185265241, abs=1e-11) == earth._K_SOMIGLIANA
    assert pytest.approx(0.00344978650684, abs=1e-14) == earth._M


def test_normal_gravity_45_deg() -> None:
    # 9.806199203 (often quoted for 45 deg) is GRS80 (g_e = 9.7803267715): evaluate
    # Somigliana with GRS80's published constants to show the source of that number,
    # then check WGS-84 against the same closed form on pymap3d's WGS-84 ellipsoid.
    def somigliana(a: float, b: float, g_e: float, g_p: float, lat: float) -> float:
        e2 = 1.0 - (b / a) ** 2
        s2 = np.sin(lat) ** 2
        return g_e * (1.0 + (b * g_p / (a * g_e) - 1.0) * s2) / np.sqrt(1.0 - e2 * s2)

    lat = np.radians(45.0)
    grs80_b = 6378137.0 * (1.0 - 1.0 / 298.257222101)
    assert somigliana(6378137.0, grs80_b, 9.7803267715, 9.8321863685, lat) == pytest.approx(
        9.806199203, abs=G_TOL
    )
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    ref = somigliana(ell.semimajor_axis, ell.semiminor_axis, 9.7803253359, 9.8321849378, lat)
    assert earth.gravity(lat, 0.0) == pytest.approx(ref, abs=1e-12)  # same formula: rounding


def test_gravity_height_term() -> None:
    # free-air gradient ~ -2 g / a (1 + f + m) ~ -3.086e-6 s^-2 at the equator
    dg = earth.gravity(0.0, 1000.0) - earth.gravity(0.0, 0.0)
    assert dg == pytest.approx(-3.086e-3, rel=2e-3)  # rel: latitude-free textbook value
    g_n = earth.gravity_n(0.3, 10.0)
    assert g_n[0] == 0.0 and g_n[1] == 0.0 and g_n[2] == -earth.gravity(0.3, 10.0)


def test_radii_closed_form() -> None:
    R_M, R_N = earth.radii(0.0)
    assert pytest.approx(earth.A, rel=1e-15) == R_N
    assert pytest.approx(earth.A * (1.0 - earth.E2), rel=1e-15) == R_M
    R_M, R_N = earth.radii(np.pi / 2)
    polar = earth.A**2 / earth.B
    assert pytest.approx(polar, rel=1e-14) == R_N
    assert pytest.approx(polar, rel=1e-14) == R_M


@pytest.mark.parametrize("lat_deg", LATS_DEG)
def test_ecef_against_pymap3d(lat_deg: float) -> None:
    lat, lon, h = np.radians(lat_deg), np.radians(-123.4), 1234.5
    ours = earth.ecef_from_geodetic(lat, lon, h)
    ref = np.array(pymap3d.geodetic2ecef(lat, lon, h, deg=False))
    # 1 nm: both are closed-form double-precision evaluations of the same ellipsoid
    np.testing.assert_allclose(ours, ref, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("lat_deg", LATS_DEG)
def test_radii_from_pymap3d_finite_differences(lat_deg: float) -> None:
    lat, lon, h = np.radians(lat_deg), 0.4, 250.0
    d = 1e-5  # rad: truncation ~R d^2/6 = 1e-4 m, rounding ~1e-9 m / 2d = 5e-5 m

    def ecef(la: float, lo: float) -> np.ndarray:
        return np.array(pymap3d.geodetic2ecef(la, lo, h, deg=False))

    dr_dlat = (ecef(lat + d, lon) - ecef(lat - d, lon)) / (2 * d)
    dr_dlon = (ecef(lat, lon + d) - ecef(lat, lon - d)) / (2 * d)
    R_M, R_N = earth.radii(lat)
    tol = 1e-3  # m: the finite-difference error budget above, with margin
    assert np.linalg.norm(dr_dlat) == pytest.approx(R_M + h, abs=tol)
    assert np.linalg.norm(dr_dlon) == pytest.approx((R_N + h) * np.cos(lat), abs=tol)


@pytest.mark.parametrize("lat_deg", LATS_DEG)
def test_C_n_e_against_pymap3d(lat_deg: float) -> None:
    lat, lon = np.radians(lat_deg), np.radians(77.0)
    C = earth.C_n_e(lat, lon)
    for i, e_n in enumerate(np.eye(3)):
        ref = np.array(pymap3d.enu2uvw(*e_n, lat, lon, deg=False))
        np.testing.assert_allclose(C[:, i], ref, atol=1e-15)  # exact trigonometry
    # Earth rate: the ECEF z axis seen in ENU
    np.testing.assert_allclose(
        earth.omega_ie_n(lat), C.T @ np.array([0.0, 0.0, earth.OMEGA_IE]), atol=1e-19
    )


@pytest.mark.parametrize("lat_deg", LATS_DEG[:-1])
def test_geodetic_and_transport_rates_against_finite_differences(lat_deg: float) -> None:
    lat, lon, h = np.radians(lat_deg), 0.1, 300.0
    v_n = np.array([21.0, -13.0, 0.7])
    dt = 0.1  # s: 2.5 m; central differences cancel the (v dt)^2 / R curvature term

    # independent lat/lon rates: move the point in ECEF, convert back with pymap3d
    r0 = np.array(pymap3d.geodetic2ecef(lat, lon, h, deg=False))
    v_e = earth.C_n_e(lat, lon) @ v_n
    after = np.array(pymap3d.ecef2geodetic(*(r0 + v_e * dt), deg=False))
    before = np.array(pymap3d.ecef2geodetic(*(r0 - v_e * dt), deg=False))
    rates_fd = (after - before) / (2 * dt)
    rates = earth.geodetic_rates(lat, h, v_n)
    # 1e-12 rad/s ~ 6 um/s on the ground; dh: 1e-7 m/s (ecef2geodetic iteration)
    np.testing.assert_allclose(rates[:2], rates_fd[:2], atol=1e-12)
    assert rates[2] == pytest.approx(rates_fd[2], abs=1e-7)

    # transport rate: dC_n_e/dt = C_n_e [omega_en_n x]
    Cp = earth.C_n_e(lat + rates_fd[0] * dt, lon + rates_fd[1] * dt)
    Cm = earth.C_n_e(lat - rates_fd[0] * dt, lon - rates_fd[1] * dt)
    W = earth.C_n_e(lat, lon).T @ (Cp - Cm) / (2 * dt)
    w_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
    # 1e-12 rad/s: 1e-6 of a typical transport rate (3e-6 rad/s)
    np.testing.assert_allclose(earth.omega_en_n(lat, h, v_n), w_fd, atol=1e-12)


# --- the scalar kernels (one implementation) against numpy references -----------------

KERNEL_LATS = np.radians([-89.0, -45.0, -12.3, 0.0, 7.5, 45.0, 60.0, 88.9])


def _radii_reference(lat: float) -> tuple[float, float]:
    w = np.sqrt(1.0 - earth.E2 * np.sin(lat) ** 2)
    return earth.A * (1.0 - earth.E2) / w**3, earth.A / w


@pytest.mark.parametrize("lat", KERNEL_LATS)
def test_radii_kernel_against_numpy_reference(lat: float) -> None:
    R_M, R_N = earth.radii_f(lat)
    ref_M, ref_N = _radii_reference(lat)
    assert pytest.approx(ref_M, rel=1e-15) == R_M and pytest.approx(ref_N, rel=1e-15) == R_N
    assert earth.radii(lat) == (R_M, R_N)  # the numpy API is the kernel
    # slopes: central differences of the reference radii
    d = 1e-6
    (mp, np_), (mm, nm) = _radii_reference(lat + d), _radii_reference(lat - d)
    dM, dN = earth.radius_slopes_f(lat)
    assert dM == pytest.approx((mp - mm) / (2 * d), rel=1e-6, abs=1e-4)
    assert dN == pytest.approx((np_ - nm) / (2 * d), rel=1e-6, abs=1e-4)


@pytest.mark.parametrize("lat", KERNEL_LATS)
def test_gravity_kernel_against_numpy_reference(lat: float) -> None:
    for h in (-400.0, 0.0, 1234.5, 9000.0):
        s2 = np.sin(lat) ** 2
        g0 = earth.G_EQUATOR * (1.0 + earth._K_SOMIGLIANA * s2) / np.sqrt(1.0 - earth.E2 * s2)
        ref = g0 * (
            1.0
            - 2.0 / earth.A * (1.0 + earth.F + earth._M - 2.0 * earth.F * s2) * h
            + 3.0 * h**2 / earth.A**2
        )
        assert earth.gravity_f(lat, h) == pytest.approx(ref, rel=1e-15)
        assert earth.gravity(lat, h) == earth.gravity_f(lat, h)


@pytest.mark.parametrize("lat", KERNEL_LATS)
def test_omega_in_kernel_against_numpy_reference(lat: float) -> None:
    h, v_n = 321.0, np.array([21.0, -13.0, 0.7])
    wie_n, wie_u, wen_e, wen_n, wen_u, rmh, rnh, c = earth.omega_in_f(lat, h, v_n[0], v_n[1])
    R_M, R_N = _radii_reference(lat)
    w_ie = earth.OMEGA_IE * np.array([0.0, np.cos(lat), np.sin(lat)])
    w_en = np.array([-v_n[1] / (R_M + h), v_n[0] / (R_N + h), v_n[0] * np.tan(lat) / (R_N + h)])
    np.testing.assert_allclose([0.0, wie_n, wie_u], w_ie, rtol=1e-15, atol=1e-22)
    np.testing.assert_allclose([wen_e, wen_n, wen_u], w_en, rtol=1e-13, atol=1e-22)
    assert rmh == pytest.approx(R_M + h, rel=1e-15) and rnh == pytest.approx(R_N + h, rel=1e-15)
    assert c == pytest.approx(np.cos(lat), rel=1e-15)
    np.testing.assert_array_equal(earth.omega_ie_n(lat), [0.0, wie_n, wie_u])
    np.testing.assert_array_equal(earth.omega_en_n(lat, h, v_n), [wen_e, wen_n, wen_u])


def test_earth_kernels_compiled_equal_interpreted() -> None:
    """Compiled (numba) and interpreted (ALIGN_NUMBA=0) kernels: the same formula."""
    import compiled

    if not compiled.ENABLED:
        pytest.skip("numba switched off: only the interpreted kernels exist")
    for lat in KERNEL_LATS:
        assert earth.radii_f(lat) == pytest.approx(earth.radii_f.py_func(lat), rel=1e-15)
        assert earth.radius_slopes_f(lat) == pytest.approx(
            earth.radius_slopes_f.py_func(lat), rel=1e-14, abs=1e-9
        )
        assert earth.gravity_f(lat, 55.0) == pytest.approx(
            earth.gravity_f.py_func(lat, 55.0), rel=1e-15
        )
        np.testing.assert_allclose(
            earth.omega_in_f(lat, 10.0, 3.0, -4.0),
            earth.omega_in_f.py_func(lat, 10.0, 3.0, -4.0),
            rtol=1e-15,
        )
