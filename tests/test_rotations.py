"""Rotations: round trips, product order, small-angle branches, project conventions."""

from __future__ import annotations

import numpy as np
import pytest

from align import rotations as R
from align.coarse import perturbed_attitude

TOL = 1e-12  # double-precision rounding of a few chained trigonometric evaluations


def random_rotvecs(rng: np.random.Generator, n: int) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(1e-6, np.pi - 1e-3, size=(n, 1))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def test_rotvec_dcm_quat_round_trips(rng: np.random.Generator) -> None:
    for rv in random_rotvecs(rng, 200):
        C = R.rotation_matrix_from_rotvec(rv)
        np.testing.assert_allclose(C @ C.T, np.eye(3), atol=TOL)
        assert np.linalg.det(C) == pytest.approx(1.0, abs=TOL)
        np.testing.assert_allclose(R.rotvec_from_rotation_matrix(C), rv, atol=1e-9)
        q = R.quat_from_rotvec(rv)
        np.testing.assert_allclose(R.rotation_matrix_from_quat(q), C, atol=TOL)
        np.testing.assert_allclose(R.quat_from_rotation_matrix(C), q * np.sign(q[0]), atol=TOL)
        np.testing.assert_allclose(R.rotvec_from_quat(q), rv, atol=1e-9)


def test_rodrigues_matches_series_exponential(rng: np.random.Generator) -> None:
    # independent: truncated power series of exp([rv x])
    for rv in random_rotvecs(rng, 20):
        K = R.skew(rv)
        E, term = np.eye(3), np.eye(3)
        for k in range(1, 40):
            term = term @ K / k
            E = E + term
        np.testing.assert_allclose(R.rotation_matrix_from_rotvec(rv), E, atol=TOL)


def test_euler_round_trip_and_definition(rng: np.random.Generator) -> None:
    for _ in range(200):
        pitch = rng.uniform(-1.5, 1.5)
        roll = rng.uniform(-np.pi, np.pi)
        yaw = rng.uniform(-np.pi, np.pi)
        C = R.C_b_n_from_euler(pitch, roll, yaw)
        np.testing.assert_allclose(C, R.rot_z(yaw) @ R.rot_x(pitch) @ R.rot_y(roll), atol=TOL)
        np.testing.assert_allclose(R.euler_from_C_b_n(C), (pitch, roll, yaw), atol=1e-9)


def test_euler_physical_meaning() -> None:
    fwd_b = np.array([0.0, 1.0, 0.0])
    # yaw +90 deg (counter-clockwise from north): the nose points west, heading 270
    C = R.C_b_n_from_euler(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(C @ fwd_b, [-1.0, 0.0, 0.0], atol=TOL)
    assert R.heading_deg_from_yaw(np.pi / 2) == pytest.approx(270.0)
    # pitch +: the nose goes up; roll +: the right side (x_b) goes down
    assert (R.C_b_n_from_euler(0.1, 0.0, 0.0) @ fwd_b)[2] > 0.0
    assert (R.C_b_n_from_euler(0.0, 0.1, 0.0) @ np.array([1.0, 0.0, 0.0]))[2] < 0.0


def test_hamilton_product_is_matrix_product_order(rng: np.random.Generator) -> None:
    for rv1, rv2 in zip(random_rotvecs(rng, 50), random_rotvecs(rng, 50), strict=True):
        q_a_b, q_b_c = R.quat_from_rotvec(rv1), R.quat_from_rotvec(rv2)
        q_a_c = R.quat_multiply(q_b_c, q_a_b)
        np.testing.assert_allclose(
            R.rotation_matrix_from_quat(q_a_c),
            R.rotation_matrix_from_quat(q_b_c) @ R.rotation_matrix_from_quat(q_a_b),
            atol=TOL,
        )
        qc = R.quat_conjugate(q_a_b)
        np.testing.assert_allclose(R.quat_multiply(q_a_b, qc), [1.0, 0.0, 0.0, 0.0], atol=TOL)


@pytest.mark.parametrize("scale", [1.0 - 1e-6, 1.0 + 1e-6])
def test_small_angle_branches_are_continuous(scale: float) -> None:
    # just either side of the series threshold 1e-8 rad: both branches must agree with
    # the exponential series to one ulp of 1 (2.2e-16; the series' next term is ~1e-32)
    rv = np.array([0.6, -0.8, 0.0]) * 1e-8 * scale
    C = R.rotation_matrix_from_rotvec(rv)
    K = R.skew(rv)
    np.testing.assert_allclose(C, np.eye(3) + K + K @ K / 2, rtol=0.0, atol=2.3e-16)
    q = R.quat_from_rotvec(rv)
    np.testing.assert_allclose(q, np.concatenate(([1.0], 0.5 * rv)), atol=1e-20)
    np.testing.assert_allclose(R.rotvec_from_quat(q), rv, rtol=1e-10, atol=0.0)
    np.testing.assert_allclose(R.rotvec_from_rotation_matrix(C), rv, rtol=1e-7, atol=0.0)


def test_orthonormalize_projects_to_rotation(rng: np.random.Generator) -> None:
    C = R.rotation_matrix_from_rotvec(np.array([0.3, -0.2, 1.1]))
    Cn = R.orthonormalize(C + 1e-6 * rng.normal(size=(3, 3)))
    np.testing.assert_allclose(Cn @ Cn.T, np.eye(3), atol=TOL)
    np.testing.assert_allclose(Cn, C, atol=1e-5)  # within the perturbation


def test_misalignment_convention() -> None:
    C_true = R.C_b_n_from_euler(0.02, -0.03, 0.4)
    phi = np.array([2e-4, -3e-4, 5e-3])
    C_comp = perturbed_attitude(C_true, phi)
    # first order: C' = (I - [phi x]) C; the neglected term is phi^2/2 ~ 1.3e-5
    np.testing.assert_allclose(C_comp, (np.eye(3) - R.skew(phi)) @ C_true, atol=2e-5)
    # exact correction of align/__init__
    np.testing.assert_allclose(R.rotation_matrix_from_rotvec(phi) @ C_comp, C_true, atol=TOL)
    # meaning: a positive phi_U lowers the computed yaw (= raises the heading) by phi_U
    level = R.C_b_n_from_euler(0.0, 0.0, 0.4)
    _, _, yaw = R.euler_from_C_b_n(perturbed_attitude(level, np.array([0.0, 0.0, 5e-3])))
    assert yaw == pytest.approx(0.4 - 5e-3, abs=TOL)
    # and a positive phi_E tilts the computed frame: the true up appears tipped north
    C_tilt = perturbed_attitude(level, np.array([1e-3, 0.0, 0.0]))
    up_b = level.T @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(C_tilt @ up_b, [0.0, 1e-3, 1.0], atol=1e-6)


# --- the scalar kernels (one implementation) against numpy references -----------------


def _rodrigues_reference(rv: np.ndarray) -> np.ndarray:
    a = np.linalg.norm(rv)
    K = R.skew(rv)
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(a) / a * K + (1.0 - np.cos(a)) / a**2 * K @ K


def _rotvecs() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = [
        np.zeros(3),
        np.array([1e-12, -2e-12, 3e-12]),
        np.array([0.0, 0.0, np.pi]),
        np.array([np.pi - 1e-9, 0.0, 0.0]),
    ]
    out += [rng.normal(size=3) * s for s in (1e-9, 1e-4, 0.1, 1.0, 2.5) for _ in range(20)]
    return out


def test_cross_is_numpys_to_the_bit(rng: np.random.Generator) -> None:
    for _ in range(200):
        a, b = rng.normal(size=3) * 10.0 ** rng.uniform(-8, 4), rng.normal(size=3)
        assert np.array_equal(R.cross(a, b), np.cross(a, b))


def test_exp_skew_kernel_against_numpy_reference() -> None:
    for rv in _rotvecs():
        E = np.array(R.exp_skew_f(*rv)).reshape(3, 3)
        np.testing.assert_allclose(E, _rodrigues_reference(rv), rtol=0, atol=4e-15)
        np.testing.assert_array_equal(R.rotation_matrix_from_rotvec(rv), E)


def test_mul_kernel_against_numpy_reference() -> None:
    rng = np.random.default_rng(8)
    for _ in range(50):
        A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        np.testing.assert_allclose(
            np.array(R.mul_f(R.mat9(A), R.mat9(B))).reshape(3, 3), A @ B, rtol=0, atol=1e-14
        )


def test_quat_from_matrix_kernel_against_numpy_reference() -> None:
    """Every Shepperd branch (trace and each diagonal largest) and the w >= 0 sign."""
    rvs = _rotvecs() + [
        np.array([3.0, 0.1, 0.0]),
        np.array([0.1, 3.0, 0.0]),
        np.array([0.0, 0.1, 3.0]),
        np.array([-3.1, 0.0, 0.05]),
    ]
    for rv in rvs:
        C = _rodrigues_reference(rv)
        q = np.array(R.quat_from_matrix_f(R.mat9(C)))
        assert q[0] >= 0.0
        np.testing.assert_allclose(R.rotation_matrix_from_quat(q), C, atol=4e-15)
        q_ref = R.quat_from_rotvec(rv)
        q_ref = q_ref if q_ref[0] >= 0 else -q_ref
        if q_ref[0] > 1e-6:  # at w = 0, q and -q are both right
            np.testing.assert_allclose(q, q_ref, atol=4e-15)
        np.testing.assert_array_equal(R.quat_from_rotation_matrix(C), q)


def test_rotation_kernels_compiled_equal_interpreted() -> None:
    import compiled

    if not compiled.ENABLED:
        pytest.skip("numba switched off: only the interpreted kernels exist")
    for rv in _rotvecs():
        x, y, z = rv.tolist()
        np.testing.assert_allclose(
            R.exp_skew_f(x, y, z), R.exp_skew_f.py_func(x, y, z), rtol=0, atol=1e-15
        )
        C = R.mat9(_rodrigues_reference(rv))
        np.testing.assert_allclose(
            R.quat_from_matrix_f(C), R.quat_from_matrix_f.py_func(C), rtol=0, atol=1e-15
        )
        np.testing.assert_allclose(R.mul_f(C, C), R.mul_f.py_func(C, C), rtol=0, atol=1e-15)
