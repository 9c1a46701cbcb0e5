"""Static coarse alignment: exact data, the paper's sensor errors, the coarse-error protocol."""

from __future__ import annotations

import numpy as np
import pytest

from align import earth
from align import rotations as R
from align.coarse import coarse_align, coarse_align_from_means, perturbed_attitude
from align.messages import ImuSample

ARCSEC = np.radians(1.0 / 3600.0)
G0 = 9.80665
DEG_H = np.radians(1.0) / 3600.0  # rad/s


def static_samples(
    C_b_n: np.ndarray,
    lat: float,
    T: float,
    dt: float,
    eps_b: np.ndarray | None = None,
    nabla_b: np.ndarray | None = None,
    arw: float = 0.0,
    vrw: float = 0.0,
    rng: np.random.Generator | None = None,
) -> list[ImuSample]:
    """Increments at rest; drift eps_b (rad/s), bias nabla_b (m/s^2), ARW (rad/sqrt(s)),
    VRW (m/s/sqrt(s)) as root PSDs."""
    n = round(T / dt)
    w_b = C_b_n.T @ earth.omega_ie_n(lat) + (0.0 if eps_b is None else eps_b)
    f_b = C_b_n.T @ np.array([0.0, 0.0, earth.gravity(lat, 0.0)]) + (
        0.0 if nabla_b is None else nabla_b
    )
    dth = np.tile(w_b * dt, (n, 1))
    dv = np.tile(f_b * dt, (n, 1))
    if rng is not None:
        dth += rng.normal(scale=arw * np.sqrt(dt), size=(n, 3))
        dv += rng.normal(scale=vrw * np.sqrt(dt), size=(n, 3))
    return [ImuSample((k + 1) * dt, dth[k], dv[k]) for k in range(n)]


def phi_of(C_comp: np.ndarray, C_true: np.ndarray) -> np.ndarray:
    """Misalignment with C_comp = (I - [phi x]) C_true (exactly: exp(-[phi x]) C_true)."""
    return R.rotvec_from_rotation_matrix(C_true @ C_comp.T)


@pytest.mark.parametrize(
    ("lat_deg", "euler_deg"),
    [(45.0, (1.0, -2.0, 30.0)), (-33.9, (-4.0, 3.0, -150.0)), (70.0, (0.5, 0.2, 95.0))],
)
def test_error_free_static_data_is_exact(lat_deg: float, euler_deg: tuple) -> None:
    lat = np.radians(lat_deg)
    C = R.C_b_n_from_euler(*np.radians(euler_deg))
    C_hat = coarse_align(static_samples(C, lat, 60.0, 0.01), lat)
    np.testing.assert_allclose(C_hat @ C_hat.T, np.eye(3), atol=1e-14)  # a rotation
    # rounding only; Euler angles follow the project convention
    assert np.linalg.norm(phi_of(C_hat, C)) < 0.01 * ARCSEC
    np.testing.assert_allclose(R.euler_from_C_b_n(C_hat), np.radians(euler_deg), atol=1e-9)


def test_paper_sensor_biases_give_the_classic_accuracy() -> None:
    lat = np.radians(45.0)
    C = R.C_b_n_from_euler(0.01, -0.02, 0.8)
    # paper: drift 0.03 deg/h, bias 1e-4 g per axis
    eps_b = np.array([1.0, -1.0, 1.0]) * 0.03 * DEG_H
    nabla_b = np.array([1.0, 1.0, -1.0]) * 1e-4 * G0
    C_hat = coarse_align_from_means(
        C.T @ np.array([0.0, 0.0, earth.gravity(lat, 0.0)]) + nabla_b,
        C.T @ earth.omega_ie_n(lat) + eps_b,
        lat,
    )
    phi = phi_of(C_hat, C)
    nab_n, eps_n = C @ nabla_b, C @ eps_b
    g = earth.gravity(lat, 0.0)
    expected = np.array(
        [
            -nab_n[1] / g,
            nab_n[0] / g,
            nab_n[0] * np.tan(lat) / g - eps_n[0] / (earth.OMEGA_IE * np.cos(lat)),
        ]
    )
    # sizes: level ~ bias/g = 1e-4 rad (0.34'), heading ~ drift/(W cos L) ~ 3e-3 rad (10')
    assert np.all(np.abs(expected[:2]) < 1.5e-4) and 1e-3 < abs(expected[2]) < 5e-3
    # first order: the neglected terms are products, phi_level phi_U ~ 5e-7 rad on the
    # level axes and phi_U^2 ~ 1e-5 rad on the heading
    np.testing.assert_allclose(phi[:2], expected[:2], atol=1.5e-6)
    assert phi[2] == pytest.approx(expected[2], abs=2e-5)


def test_paper_sensor_noise_scatter() -> None:
    rng = np.random.default_rng(42)
    lat, T, dt = np.radians(45.0), 300.0, 0.01
    C = R.C_b_n_from_euler(-0.01, 0.015, -2.0)
    arw = 0.003 * np.radians(1.0) / 60.0  # 0.003 deg/sqrt(h) -> rad/sqrt(s)
    vrw = 1e-5 * G0  # 1e-5 g/sqrt(Hz) -> m/s/sqrt(s)
    phi = phi_of(coarse_align(static_samples(C, lat, T, dt, arw=arw, vrw=vrw, rng=rng), lat), C)
    # noise of the means: vrw/sqrt(T) on f, arw/sqrt(T) on omega
    sig_level = vrw / np.sqrt(T) / G0
    sig_head = arw / np.sqrt(T) / (earth.OMEGA_IE * np.cos(lat))
    # 4 sigma: fails by chance once in ~16000 runs per axis (seeded here anyway)
    assert np.all(np.abs(phi[:2]) < 4 * sig_level)
    assert abs(phi[2]) < 4 * np.hypot(sig_head, np.tan(lat) * sig_level)


def test_perturbed_attitude_protocol() -> None:
    C = R.C_b_n_from_euler(0.03, -0.01, 1.2)
    phi = np.radians([1.0, 1.0, 1.0])  # the paper's 1 deg coarse error
    C_bad = perturbed_attitude(C, phi)
    np.testing.assert_allclose(phi_of(C_bad, C), phi, atol=1e-14)
    np.testing.assert_allclose(C_bad @ C_bad.T, np.eye(3), atol=1e-14)
