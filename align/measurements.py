"""Measurement models of the 26-state filter (paper section 4).

Every model answers one interface, :class:`MeasurementModel`: ``name``; ``measure(p)``,
one :class:`Measurement` (the nonlinear measurement z computed from the navigators'
outputs, its H (m, 26) and R (m, m)) or ``None`` when the measurement is unavailable
(non-finite inputs, no aiding speed yet, no fresh barometer sample); and its parts
``evaluate(p)`` (z), ``jacobian(p)`` (H), ``covariance(p)`` (R). Each model fills the
three in one compiled kernel (``fill_*``): the filter builds them 10 times a second, and
numpy calls on 3-vectors cost more than the maths. ``p`` is the :class:`LinearizationPoint`
of the update, built by :func:`linearization_point` from what the aligner holds; the
models' own parameters (noise sigmas, the constraint's slip, pitch and squat gains) are
fixed when :func:`measurement_models` builds them from the configuration.

The innovation is ``z - H x``; in the closed-loop filter x is zero after each reset, so
the innovation is ``z`` itself. The tests finite-difference every ``evaluate`` against its
``jacobian``.

Sign conventions: those of :mod:`align.error_model` (errors are computed - true;
``alpha`` is ``alpha_true - alpha_hat``; ``C_b_m = rotation_matrix_from_rotvec(alpha)``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from align.constraint import ConstraintDeviation
from align.dead_reckoning import _cross
from align.error_model import (
    _ALPHA,
    _DV,
    _PHI,
    _PHI_D,
    DPOS,
    I_BARO,
    I_DK,
    N_STATES,
    _dr_velocity_error_partials,
    _f3,
    _mm,
    _mv,
    _skew,
)
from align.linearization import LinearizationPoint
from align.rotations import rotvec_from_matrix_f, rotvec_from_rotation_matrix
from compiled import jit

if TYPE_CHECKING:
    from align.aligner_config import AlignerConfig


@dataclass(frozen=True, slots=True)
class Measurement:
    """One measurement set: name, z (m,), H (m, 26), R (m, m)."""

    name: str
    z: np.ndarray
    H: np.ndarray
    R: np.ndarray


# --- nonlinear measurement functions ----------------------------------------------------


def attitude_difference(C_b_n_sins: np.ndarray, C_b_n_dr: np.ndarray) -> np.ndarray:
    """Small rotation between the two attitudes, ENU, rad, shape (3,).

    ``rotvec(C_dr C_sins^T)``: with both computed attitudes written as
    ``(I - [phi x]) C_b_n`` this is ``phi - phi_D`` to first order, with no Euler-angle
    singularity. Both navigators share the b frame (same gyros), so no b-frame term enters.
    """
    return rotvec_from_rotation_matrix(C_b_n_dr @ C_b_n_sins.T)


@jit
def _dr_velocity_n(C_b_n_dr: np.ndarray, C_m_b: np.ndarray, v_imu_m: np.ndarray) -> np.ndarray:
    """DR velocity of the IMU point in n, m/s: ``C_b_n_D C_m_b v_imu_m``, shape (3,)."""
    return _mv(C_b_n_dr, _mv(C_m_b, v_imu_m))


@jit
def _nhc_velocity(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
) -> np.ndarray:
    v_imu_m = _mv(C_b_m, _mv(C_b_n.T, v_n))
    w = _mv(C_b_m, omega_nb_b)
    wx, wy, wz = w[0], w[1], w[2]
    rx, ry, rz = r_imu_m[0], r_imu_m[1], r_imu_m[2]
    # x and z of v_imu_m - omega_nb_m x r_imu_m
    return np.array([v_imu_m[0] - (wy * rz - wz * ry), v_imu_m[2] - (wx * ry - wy * rx)])


def nhc_velocity(
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
) -> np.ndarray:
    """Lateral (x_m) and vertical (z_m) velocity of the rear-axle centre, m/s, shape (2,).

    The SINS velocity of the IMU point is projected into m with the current installation
    estimate and moved to the rear axle (where the constraint holds) with
    ``v_axle = v_imu - omega_nb x r_imu`` (all in m). Zero when there is no slip or jump.
    """
    return _nhc_velocity(_f3(C_b_n), _f3(v_n), _f3(C_b_m), _f3(omega_nb_b), _f3(r_imu_m))


# --- row fillers (compiled with the filter) and builders --------------------------------
# The fillers write z and H into the caller's arrays and return False, writing nothing,
# for non-finite inputs; the models below take their H rows from them. The stand-alone
# builders wrap them into a Measurement from plain arrays (scripts/covariance_limit.py
# uses them on a truth trajectory, where there is no linearisation point).


@jit
def fill_velocity(
    z: np.ndarray,
    H: np.ndarray,
    v_sins_n: np.ndarray,
    C_b_n_dr: np.ndarray,
    v_imu_m: np.ndarray,
    speed: float,
    C_m_b: np.ndarray,
    lever_alpha: np.ndarray,
) -> bool:
    """z (3,), H (3, 26) of :func:`align.array_measurements.velocity_measurement`."""
    if not (
        np.isfinite(v_sins_n).all()
        and np.isfinite(C_b_n_dr).all()
        and np.isfinite(v_imu_m).all()
        and np.isfinite(speed)
    ):
        return False
    v_dr = _dr_velocity_n(C_b_n_dr, C_m_b, v_imu_m)
    z[:] = v_sins_n - v_dr
    J_phi, J_alpha, J_dk = _dr_velocity_error_partials(
        C_b_n_dr, v_dr, v_imu_m, speed, C_m_b, lever_alpha
    )
    H[:, :] = 0.0
    for i in range(3):
        H[i, _DV + i] = 1.0
    H[:, _PHI_D : _PHI_D + 3] = -J_phi
    H[:, _ALPHA : _ALPHA + 3] = -J_alpha
    H[:, I_DK] = -J_dk
    return True


@jit
def fill_nhc(
    z: np.ndarray,
    H: np.ndarray,
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
) -> bool:
    """z (2,), H (2, 26) of :func:`align.array_measurements.nhc_measurement`."""
    if not (
        np.isfinite(C_b_n).all()
        and np.isfinite(v_n).all()
        and np.isfinite(C_b_m).all()
        and np.isfinite(omega_nb_b).all()
    ):
        return False
    z[:] = _nhc_velocity(C_b_n, v_n, C_b_m, omega_nb_b, r_imu_m)
    C_n_m = _mm(C_b_m, C_b_n.T)
    v_imu_m = _mv(C_n_m, v_n)
    omega_m = _mv(C_b_m, omega_nb_b)
    H_phi = -_mm(C_n_m, _skew(v_n))
    H_alpha = _skew(v_imu_m) + _mm(_skew(r_imu_m), _skew(omega_m))
    H[:, :] = 0.0
    for k in range(2):  # rows x and z of the m-frame velocity error
        row = 2 * k
        H[k, _DV : _DV + 3] = C_n_m[row]
        H[k, _PHI : _PHI + 3] = H_phi[row]
        H[k, _ALPHA : _ALPHA + 3] = H_alpha[row]
    return True


@jit
def fill_attitude(
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    C_b_n: np.ndarray,
    C_b_n_dr: np.ndarray,
    sigma: float,
) -> bool:
    """z (3,), H (3, 26), R (3, 3) of :class:`AttitudeDifference`."""
    if not (np.isfinite(C_b_n).all() and np.isfinite(C_b_n_dr).all()):
        return False
    C = _mm(C_b_n_dr, C_b_n.T)
    z[0], z[1], z[2] = rotvec_from_matrix_f(
        (C[0, 0], C[0, 1], C[0, 2], C[1, 0], C[1, 1], C[1, 2], C[2, 0], C[2, 1], C[2, 2])
    )
    H[:, :] = 0.0
    R[:, :] = 0.0
    for i in range(3):
        H[i, _PHI + i] = 1.0
        H[i, _PHI_D + i] = -1.0
        R[i, i] = sigma**2
    return True


@jit
def fill_along_track_row(
    row: np.ndarray, H: np.ndarray, C_m_n: np.ndarray, dv_n: np.ndarray
) -> None:
    """``row`` (26,) of :func:`along_track_jacobian`."""
    u = (C_m_n[0, 1], C_m_n[1, 1], C_m_n[2, 1])
    for j in range(row.shape[0]):
        row[j] = u[0] * H[0, j] + u[1] * H[1, j] + u[2] * H[2, j]
    turn = _cross(u, (dv_n[0], dv_n[1], dv_n[2]))
    for i in range(3):
        row[_PHI_D + i] -= turn[i]
        row[_ALPHA + i] += turn[0] * C_m_n[0, i] + turn[1] * C_m_n[1, i] + turn[2] * C_m_n[2, i]


def along_track_jacobian(H: np.ndarray, C_m_n: np.ndarray, dv_n: np.ndarray) -> np.ndarray:
    """H (1, 26) of ``u . dv_n``, the velocity difference ``dv_n`` (H (3, 26)) along the DR's
    vehicle axis ``u = C_m_n[:, 1]``.

    ``u`` turns with the DR attitude and the installation estimate; ``u . v_DR`` does not
    (it is the speed), but ``u . dv_n`` does as soon as ``dv_n`` has a part across the axis:
    in a slide several m/s, so the row's heading sensitivity is ``V sin(beta)``, not zero.
    With ``C_m_n_hat = (I - [theta x]) C_m_n``, ``theta = phi_D - C_m_n alpha``, the extra
    term is ``-(u x dv_n) . theta``.
    """
    row = np.empty((1, N_STATES))
    fill_along_track_row(row[0], _f3(H), _f3(C_m_n), _f3(dv_n))
    return row


@jit
def fill_velocity_covariance(
    R: np.ndarray,
    C_m_n: np.ndarray,
    sigma_speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
) -> None:
    """R (3, 3) of :func:`align.array_measurements.velocity_noise_along_track`: the speed's
    noise along the vehicle axis, the constraint's across it."""
    s_u, s_r, s_w = sigma_speed**2, sigma_lateral**2, sigma_vertical**2
    for i in range(3):
        for j in range(3):
            R[i, j] = (
                s_u * (C_m_n[i, 1] * C_m_n[j, 1])
                + s_r * (C_m_n[i, 0] * C_m_n[j, 0])
                + s_w * (C_m_n[i, 2] * C_m_n[j, 2])
            )


@jit
def fill_velocity_difference(
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    v_n: np.ndarray,
    C_b_n_dr: np.ndarray,
    C_m_b: np.ndarray,
    v_imu_m: np.ndarray,
    v_imu_m_lin: np.ndarray,
    speed_lin: float,
    lever_alpha: np.ndarray,
    expected_m: np.ndarray,
    sigma_speed: float,
    sigma_lateral: float,
    sigma_vertical: float,
) -> bool:
    """z, H, R of :class:`VelocityDifference`: (3,), (3, 26), (3, 3), or along the vehicle
    axis only when ``z`` has one element: (1,), (1, 26), (1, 1)."""
    # H at the SINS speed moved to the sensor (``speed_lin``), z at the measured one: H
    # must not carry the speed's own noise (see LinearizationPoint)
    z_lin, H_lin = np.empty(3), np.empty((3, N_STATES))
    if not (
        np.isfinite(v_imu_m).all()
        and fill_velocity(z_lin, H_lin, v_n, C_b_n_dr, v_imu_m_lin, speed_lin, C_m_b, lever_alpha)
    ):
        return False
    C_m_n = _mm(C_b_n_dr, C_m_b)
    dz = v_n - _dr_velocity_n(C_b_n_dr, C_m_b, v_imu_m) - _mv(C_m_n, expected_m)
    if z.shape[0] == 1:
        z[0] = C_m_n[0, 1] * dz[0] + C_m_n[1, 1] * dz[1] + C_m_n[2, 1] * dz[2]
        fill_along_track_row(H[0], H_lin, C_m_n, z_lin)
        R[0, 0] = sigma_speed**2
    else:
        z[:] = dz
        H[:, :] = H_lin
        fill_velocity_covariance(R, C_m_n, sigma_speed, sigma_lateral, sigma_vertical)
    return True


@jit
def fill_constraint(
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    C_b_n: np.ndarray,
    v_n: np.ndarray,
    C_b_m: np.ndarray,
    omega_nb_b: np.ndarray,
    r_imu_m: np.ndarray,
    expected_m: np.ndarray,
    sigma_lateral: float,
    sigma_vertical: float,
) -> bool:
    """z (2,), H (2, 26), R (2, 2) of :class:`NonHolonomic`."""
    if not fill_nhc(z, H, C_b_n, v_n, C_b_m, omega_nb_b, r_imu_m):
        return False
    z[0] -= expected_m[0]
    z[1] -= expected_m[2]
    R[:, :] = 0.0
    R[0, 0] = sigma_lateral**2
    R[1, 1] = sigma_vertical**2
    return True


# --- the measurement models -------------------------------------------------------------


class MeasurementModel(ABC):
    """One measurement of the filter: ``name``, z, H, R at a linearisation point."""

    __slots__ = ()
    name: ClassVar[str]

    @abstractmethod
    def measure(self, p: LinearizationPoint) -> Measurement | None:
        """z, H and R as one :class:`Measurement`, from one compiled kernel; None when the
        inputs are missing or not finite."""

    def evaluate(self, p: LinearizationPoint) -> np.ndarray:
        """The nonlinear measurement z (m,) from the navigators' values."""
        return self._measured(p).z

    def jacobian(self, p: LinearizationPoint) -> np.ndarray:
        """H (m, 26): ``dz = H dx`` to first order in the error state."""
        return self._measured(p).H

    def covariance(self, p: LinearizationPoint) -> np.ndarray:
        """R (m, m)."""
        return self._measured(p).R

    def _measured(self, p: LinearizationPoint) -> Measurement:
        m = self.measure(p)
        if m is None:
            raise ValueError(f"{self.name}: inputs missing or not finite at t = {p.t}")
        return m


def _arrays(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty z (m,), H (m, 26), R (m, m) for a kernel to fill."""
    return np.empty(m), np.empty((m, N_STATES)), np.empty((m, m))


@dataclass(frozen=True, slots=True)
class AttitudeDifference(MeasurementModel):
    """SINS-minus-DR attitude (3), rad: ``rotvec(C_b_n_D C_b_n^T)`` (see
    :func:`attitude_difference`); H = [I on phi, -I on phi_D]; R = sigma^2 I."""

    sigma_rad: float
    name: ClassVar[str] = "attitude"

    def measure(self, p: LinearizationPoint) -> Measurement | None:
        z, H, R = _arrays(3)
        if not fill_attitude(z, H, R, _f3(p.C_b_n), _f3(p.C_b_n_dr), self.sigma_rad):
            return None
        return Measurement(self.name, z, H, R)


@dataclass(frozen=True, slots=True)
class VelocityDifference(MeasurementModel):
    """SINS-minus-DR velocity, ENU (3) or along the vehicle axis only (1), m/s.

    The DR velocity ``C_b_n_D C_m_b v_imu_m`` assumes the rear axle moves along y_m; the
    constraint's known deviation (body squat, along z_m of the DR) is removed from z.
    ``dz = dv - dv_D(phi_D, alpha, dK)``, linearised at the SINS speed
    (:class:`~align.linearization.LinearizationPoint`: ``speed_lin``); along the vehicle
    axis, H is :func:`along_track_jacobian`. R: ``sigma_speed`` along the vehicle axis
    (the aiding sensor), the constraint's sigmas across it; ``along_track_only`` (when the
    explicit constraint is used too, so as not to count it twice) keeps the one
    along-track row, see :func:`align.array_measurements.velocity_noise_along_track`.
    Unavailable until the first aiding speed (``speed_valid``).
    """

    sigma_speed: float
    constraint: ConstraintDeviation
    along_track_only: bool
    name: ClassVar[str] = "velocity"

    def measure(self, p: LinearizationPoint) -> Measurement | None:
        if not (p.speed_valid and math.isfinite(p.speed)):
            return None
        z, H, R = _arrays(1 if self.along_track_only else 3)
        sig_lat, sig_vert = (0.0, 0.0) if self.along_track_only else self.constraint.sigmas(p)
        if not fill_velocity_difference(
            z,
            H,
            R,
            _f3(p.v_n),
            _f3(p.C_b_n_dr),
            _f3(p.C_m_b),
            _f3(p.v_imu_m),
            _f3(p.v_imu_m_lin),
            float(p.speed_lin),
            _f3(p.lever_alpha),
            self.constraint.expected_m(p),
            self.sigma_speed,
            sig_lat,
            sig_vert,
        ):
            return None
        return Measurement(self.name, z, H, R)


@dataclass(frozen=True, slots=True)
class NonHolonomic(MeasurementModel):
    """Non-holonomic constraint (2): lateral (x_m) and vertical (z_m) rear-axle velocity,
    minus the constraint's known deviation (body squat, along z_m), m/s.

    ``r_imu_m``: the IMU's offset from the rear-axle centre, m. z: :func:`nhc_velocity`;
    H: see :func:`align.array_measurements.nhc_measurement`; R:
    ``diag(constraint.sigmas(p)^2)``.
    """

    r_imu_m: tuple[float, float, float]
    constraint: ConstraintDeviation
    name: ClassVar[str] = "nhc"

    def measure(self, p: LinearizationPoint) -> Measurement | None:
        z, H, R = _arrays(2)
        sig_lat, sig_vert = self.constraint.sigmas(p)
        if not fill_constraint(
            z,
            H,
            R,
            _f3(p.C_b_n),
            _f3(p.v_n),
            _f3(p.C_b_m),
            _f3(p.omega_nb_b),
            _f3(self.r_imu_m),
            self.constraint.expected_m(p),
            sig_lat,
            sig_vert,
        ):
            return None
        return Measurement(self.name, z, H, R)


@dataclass(frozen=True, slots=True)
class BaroHeight(MeasurementModel):
    """SINS height minus barometric height (1), m, the height less the bias estimate;
    ``sigma_m`` its white noise (the bias is the state BARO: H 1 on the height, -1 on it).
    Unavailable without a fresh sample (``baro_height`` None)."""

    sigma_m: float
    name: ClassVar[str] = "baro"

    def measure(self, p: LinearizationPoint) -> Measurement | None:
        if p.baro_height is None or not (math.isfinite(p.h) and math.isfinite(p.baro_height)):
            return None
        H = np.zeros((1, N_STATES))
        H[0, DPOS.start + 2] = 1.0
        H[0, I_BARO] = -1.0
        return Measurement(
            self.name, np.array([p.h - p.baro_height]), H, np.array([[self.sigma_m**2]])
        )


MEASUREMENT_NAMES = tuple(
    model.name for model in (AttitudeDifference, VelocityDifference, NonHolonomic, BaroHeight)
)  # in the order the filter applies them


def measurement_models(cfg: AlignerConfig) -> tuple[MeasurementModel, ...]:
    """The enabled models of ``cfg``, in the order the filter applies them (attitude,
    velocity, constraint, barometer); the two constraint users share one deviation."""
    constraint = ConstraintDeviation.from_config(cfg)
    models: list[MeasurementModel] = []
    if cfg.use_attitude_difference:
        models.append(AttitudeDifference(cfg.attitude_difference_sigma))
    if cfg.use_velocity_difference:
        models.append(VelocityDifference(cfg.speed_noise, constraint, along_track_only=cfg.use_nhc))
    if cfg.use_nhc:
        r = tuple(float(c) for c in cfg.r_imu_m)
        models.append(NonHolonomic((r[0], r[1], r[2]), constraint))
    if cfg.use_baro:
        models.append(BaroHeight(cfg.baro_noise))
    return tuple(models)
