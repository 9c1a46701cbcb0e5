"""The moving-base aligner: SINS + gyro/radar DR + 25-state Kalman filter, closed loop.

Feed sensor messages in time order (:meth:`Aligner.on_imu`, :meth:`on_speed`,
:meth:`on_baro`). The navigators run at the IMU rate; the filter predicts and updates at
``update_rate_hz`` with the increments accumulated in between, then feeds every estimate
back (SINS attitude, velocity, position; DR attitude, position; gyro and accelerometer
compensation; installation angles and scale factor of the speed conversion) and resets
those error states to zero. Faulty input (non-finite values, time stamps that do not
advance, IMU gaps, speed spikes) is detected, counted, reported in :attr:`events` and
skipped; it never raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from align import _kernels
from align import error_model as em
from align import measurements as ms
from align.dead_reckoning import DeadReckoning, DRState, imu_velocity_m_from_speed
from align.earth import omega_en_n, omega_ie_n, radii
from align.kalman import chi2_quantile, correct
from align.messages import BaroSample, ImuSample, SpeedSample
from align.rotations import rotation_matrix_from_rotvec
from align.strapdown import NavState, Strapdown

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
G0 = 9.80665


def _vec(x: tuple[float, float, float]) -> np.ndarray:
    return np.array(x, dtype=float)


@dataclass(frozen=True)
class AlignerConfig:
    """Filter model and options; SI units (rad, m, s) unless the name says otherwise.

    Noise densities are root PSDs: ``gyro_arw`` rad/sqrt(s), ``accel_vrw`` m/s/sqrt(s).
    Lever arms are m-frame offsets from the rear-axle centre, m.
    """

    gyro_drift_sigma: float = 0.03 * DEG / 3600.0
    gyro_arw: float = 0.003 * DEG / 60.0
    accel_bias_sigma: float = 1e-4 * G0
    accel_vrw: float = 1e-5 * G0
    speed_noise: float = 0.1  # m/s, white, per speed sample
    speed_rate_hz: float = 50.0  # nominal, converts speed_noise into a PSD for the DR
    scale_factor_sigma: float = 1e-3
    scale_factor_tau: float = 300.0
    installation_sigma: float = 15.0 * ARCMIN
    attitude_sigma: tuple[float, float, float] = (DEG, DEG, DEG)
    position_sigma: float = 15.0
    velocity_sigma: float = 0.1
    attitude_difference_sigma: float = 2.0 * ARCMIN / 60.0  # 2 arcsec: same gyros
    nhc_sigma: float = 0.05  # m/s: real tyres slip a little
    baro_noise: float = 0.5
    baro_bias_sigma: float = 0.0  # not a state: added to the baro noise
    r_imu_m: tuple[float, float, float] = (0.0, 1.35, 0.3)
    r_sensor_m: tuple[float, float, float] = (0.0, 2.5, 0.2)
    use_attitude_difference: bool = True
    use_velocity_difference: bool = True
    use_nhc: bool = True
    use_baro: bool = True
    gate_probability: float = 0.9999
    update_rate_hz: float = 10.0
    aiding: Literal["radar", "odometer"] = "radar"
    max_speed_step: float = 3.0  # m/s between consecutive speed samples: above, a spike
    max_speed: float = 100.0  # m/s


@dataclass(frozen=True)
class AlignerEstimate:
    """Snapshot of the filter (angles rad, rates rad/s, accelerations m/s^2)."""

    t: float
    phi_sigma: np.ndarray  # (3,) E, N, U, from P after the last update
    alpha: np.ndarray
    alpha_sigma: np.ndarray
    dK: float
    dK_sigma: float
    eps: np.ndarray
    eps_sigma: np.ndarray
    nabla: np.ndarray
    nabla_sigma: np.ndarray
    rejected: dict[str, int]
    nis: dict[str, float]  # mean NIS per measurement (accepted and rejected)


def initial_covariance(cfg: AlignerConfig, lat: float, h: float) -> np.ndarray:
    """P0 (25, 25). The DR starts from the SINS's attitude and position, so the phi and
    phi_D blocks (and the two position blocks) are fully correlated."""
    P = np.zeros((em.N_STATES, em.N_STATES))
    att = np.diag(np.square(cfg.attitude_sigma))
    for a in (em.PHI, em.PHI_D):
        for b in (em.PHI, em.PHI_D):
            P[a, b] = att
    R_M, R_N = radii(lat)
    sp = cfg.position_sigma
    pos = np.diag([(sp / (R_M + h)) ** 2, (sp / ((R_N + h) * math.cos(lat))) ** 2, sp**2])
    for a in (em.DPOS, em.DPOS_D):
        for b in (em.DPOS, em.DPOS_D):
            P[a, b] = pos
    P[em.DV, em.DV] = np.eye(3) * cfg.velocity_sigma**2
    P[em.EPS, em.EPS] = np.eye(3) * cfg.gyro_drift_sigma**2
    P[em.NABLA, em.NABLA] = np.eye(3) * cfg.accel_bias_sigma**2
    P[em.ALPHA, em.ALPHA] = np.eye(3) * cfg.installation_sigma**2
    P[em.I_DK, em.I_DK] = cfg.scale_factor_sigma**2
    # a tiny floor keeps Cholesky of S well defined with exactly correlated blocks
    return P + np.eye(em.N_STATES) * 1e-30


class Aligner:
    """Closed-loop fine alignment on a moving base, one message at a time."""

    def __init__(self, config: AlignerConfig, initial_nav: NavState) -> None:
        self.cfg = config
        self._sins = Strapdown(initial_nav)
        self._r_i = _vec(config.r_imu_m)
        self._r_s = _vec(config.r_sensor_m)
        self._alpha_hat = np.zeros(3)
        self._dk_hat = 0.0
        self._eps_hat = np.zeros(3)
        self._nabla_hat = np.zeros(3)
        self._eps_f = (0.0, 0.0, 0.0)
        self._nabla_f = (0.0, 0.0, 0.0)
        self._dr = DeadReckoning(
            DRState(initial_nav.t, np.array(initial_nav.C_b_n, dtype=float),
                    initial_nav.lat, initial_nav.lon, initial_nav.h),
            np.eye(3), self._r_s, self._r_i,
        )
        self.x = np.zeros(em.N_STATES)
        self.P = initial_covariance(config, initial_nav.lat, initial_nav.h)
        self._noise = em.NoiseModel(
            config.gyro_arw, config.accel_vrw, config.scale_factor_sigma,
            config.scale_factor_tau, config.speed_noise / math.sqrt(config.speed_rate_hz),
        )
        self._Qc = em.Q_matrix(self._noise)
        self._acc = [0.0] * 7  # T, sum dtheta_b (3), sum dv_b (3), compensated
        self._t_imu = float(initial_nav.t)
        self._imu_dt: float | None = None
        self._t_update = float(initial_nav.t)
        self._speed: float | None = None  # raw, last valid
        self._t_speed = -math.inf
        self._baro: BaroSample | None = None
        self._t_baro = -math.inf
        self._omega_nb_b = np.zeros(3)
        self.events: list[tuple[float, str]] = []
        self.rejections: list[tuple[float, str, float]] = []
        self.rejected: dict[str, int] = {"attitude": 0, "velocity": 0, "nhc": 0, "baro": 0}
        self._nis_sum: dict[str, float] = dict.fromkeys(self.rejected, 0.0)
        self._nis_n: dict[str, int] = dict.fromkeys(self.rejected, 0)
        self.faults: dict[str, int] = {}
        self._gates = {m: chi2_quantile(config.gate_probability, m) for m in (1, 2, 3)}
        self._work = np.zeros((4, em.N_STATES, em.N_STATES))  # scratch of the kernels
        self._lin: tuple = ()  # linearisation of the last _predict, for _update

    # --- input ------------------------------------------------------------------------

    def _fault(self, t: float, kind: str, text: str) -> None:
        self.faults[kind] = self.faults.get(kind, 0) + 1
        self.events.append((float(t), text))

    def on_speed(self, s: SpeedSample) -> None:
        """Aiding speed along y_m at the sensor point, m/s (radar or odometer)."""
        if not (math.isfinite(s.t) and math.isfinite(s.speed)):
            self._fault(s.t, "speed_nonfinite", "speed sample not finite: skipped")
            return
        if s.t <= self._t_speed:
            self._fault(s.t, "speed_time", f"speed time stamp {s.t} not after "
                        f"{self._t_speed}: skipped")
            return
        if abs(s.speed) > self.cfg.max_speed or (
            self._speed is not None and abs(s.speed - self._speed) > self.cfg.max_speed_step
        ):
            self._fault(s.t, "speed_spike", f"speed spike {s.speed:.2f} m/s: skipped")
            return
        self._speed = float(s.speed)
        self._t_speed = float(s.t)

    def on_baro(self, b: BaroSample) -> None:
        if not (math.isfinite(b.t) and math.isfinite(b.height)):
            self._fault(b.t, "baro_nonfinite", "baro sample not finite: skipped")
            return
        if b.t <= self._t_baro:
            self._fault(b.t, "baro_time", "baro time stamp not advancing: skipped")
            return
        self._baro = b
        self._t_baro = float(b.t)

    def on_imu(self, s: ImuSample) -> None:
        """One IMU interval ending at ``s.t``: navigators, then the filter at its rate."""
        # plain floats: numpy calls on 3-vectors would dominate the per-sample cost
        ax, ay, az = np.asarray(s.dtheta_b, dtype=float).tolist()
        ux, uy, uz = np.asarray(s.dv_b, dtype=float).tolist()
        if not math.isfinite(s.t + ax + ay + az + ux + uy + uz):
            self._fault(s.t, "imu_nonfinite", "IMU sample not finite: skipped")
            return
        dt = s.t - self._t_imu
        if dt <= 0.0:
            self._fault(s.t, "imu_time", f"IMU time stamp {s.t} not after {self._t_imu}: "
                        "skipped")
            return
        if self._imu_dt is None:
            self._imu_dt = dt
        elif dt > 2.0 * self._imu_dt * 1.01:
            # the increments cover one nominal interval: hold them over the gap
            n_missing = round(dt / self._imu_dt) - 1
            self._fault(s.t, "imu_gap", f"IMU gap of {dt:.4f} s ({n_missing} samples "
                        "missing): bridged with the last rates")
            k = dt / self._imu_dt
            ax, ay, az, ux, uy, uz = ax * k, ay * k, az * k, ux * k, uy * k, uz * k
        else:
            # a slowly varying nominal interval (clock jitter) follows the data
            self._imu_dt += 0.01 * (dt - self._imu_dt)
        ex, ey, ez = self._eps_f
        bx, by, bz = self._nabla_f
        dth_c = (ax - ex * dt, ay - ey * dt, az - ez * dt)
        dvb_c = (ux - bx * dt, uy - by * dt, uz - bz * dt)
        self._sins.propagate(s.t, dth_c, dvb_c)
        speed = 0.0 if self._speed is None else self._speed / (1.0 + self._dk_hat)
        self._dr.propagate(s.t, dth_c, speed)
        self._t_imu = float(s.t)
        acc = self._acc
        acc[0] += dt
        acc[1] += dth_c[0]
        acc[2] += dth_c[1]
        acc[3] += dth_c[2]
        acc[4] += dvb_c[0]
        acc[5] += dvb_c[1]
        acc[6] += dvb_c[2]
        if s.t - self._t_update >= 1.0 / self.cfg.update_rate_hz - 1e-9:
            self._filter_step(s.t)

    # --- filter -----------------------------------------------------------------------

    def _filter_step(self, t: float) -> None:
        self._predict(t)
        self._update(t)

    def _predict(self, t: float) -> None:
        """Time update over the accumulated interval; linearisation kept for _update."""
        cfg = self.cfg
        acc = self._acc
        nav = self._sins.state
        dr = self._dr.state
        T = acc[0]
        C = nav.C_b_n
        f_n = C @ (np.array(acc[4:7]) / T)
        w_in_n = omega_ie_n(nav.lat) + omega_en_n(nav.lat, nav.h, nav.v_n)
        self._omega_nb_b = np.array(acc[1:4]) / T - C.T @ w_in_n
        C_b_m = rotation_matrix_from_rotvec(self._alpha_hat)
        C_m_b = C_b_m.T
        omega_m = C_b_m @ self._omega_nb_b
        speed = 0.0 if self._speed is None else self._speed / (1.0 + self._dk_hat)
        v_imu_m = imu_velocity_m_from_speed(speed, omega_m, self._r_s, self._r_i)
        v_dr_n = dr.C_b_n @ (C_m_b @ v_imu_m)
        lever = em.lever_arm_alpha_partial(omega_m, self._r_s, self._r_i)
        F = em.F_matrix(nav, dr, f_n, v_dr_n, v_imu_m, speed, C_m_b,
                        cfg.scale_factor_tau, lever)
        G = em.G_matrix(nav, dr, C_m_b)
        GQGt = G @ self._Qc @ G.T
        if _kernels.ENABLED:
            _kernels.predict_covariance(self.P, F, GQGt, T, self._work)
        else:
            Phi, Qd = em.discretize(F, GQGt, T)
            self.P = Phi @ self.P @ Phi.T + Qd
        self._dk_hat *= math.exp(-T / cfg.scale_factor_tau)
        acc[:] = [0.0] * 7
        self._t_update = t
        self._lin = (nav, dr, v_imu_m, speed, C_b_m, C_m_b, lever)

    def _measurements(self, t: float) -> list[ms.Measurement | None]:
        cfg = self.cfg
        nav, dr, v_imu_m, speed, C_b_m, C_m_b, lever = self._lin
        meas: list[ms.Measurement | None] = []
        if cfg.use_attitude_difference:
            meas.append(ms.attitude_measurement(nav.C_b_n, dr.C_b_n,
                                                cfg.attitude_difference_sigma))
        if cfg.use_velocity_difference and self._speed is not None:
            meas.append(ms.velocity_measurement(nav.v_n, dr.C_b_n, v_imu_m, speed, C_m_b,
                                                cfg.speed_noise, lever))
        if cfg.use_nhc:
            meas.append(ms.nhc_measurement(nav.C_b_n, nav.v_n, C_b_m, self._omega_nb_b,
                                           self._r_i, cfg.nhc_sigma))
        if cfg.use_baro and self._baro is not None and t - self._t_baro < 1.0:
            meas.append(ms.baro_measurement(
                nav.h, self._baro.height, math.hypot(cfg.baro_noise, cfg.baro_bias_sigma)))
            self._baro = None
        return meas

    def _update(self, t: float) -> None:
        """Sequential gated updates (each gated on the P left by the previous one), then
        the closed-loop feedback."""
        x, P = self.x, self.P
        for m in self._measurements(t):
            if m is None:
                continue
            gate = self._gates.get(m.z.size)
            if _kernels.ENABLED:
                nis, status = _kernels.joseph_correct(
                    x, P, m.z, m.H, m.R, -1.0 if gate is None else gate, self._work)
                accepted = status == 0
            else:
                try:
                    res = correct(x, P, m.z, m.H, m.R, gate=gate)
                except np.linalg.LinAlgError:
                    status = 2
                else:
                    status, nis, accepted = 0, res.nis, res.accepted
                    x, P = res.x, res.P
            if status == 2:
                self._fault(t, "numerical", f"{m.name}: innovation covariance not PD: "
                            "skipped")
                continue
            self._nis_sum[m.name] += nis
            self._nis_n[m.name] += 1
            if not accepted:
                self.rejected[m.name] += 1
                self.rejections.append((float(t), m.name, nis))
        self.P = P
        self._feedback(x)

    def _feedback(self, x: np.ndarray) -> None:
        self._sins.correct(x[em.PHI], x[em.DV], x[6], x[7], x[8])
        self._dr.correct(x[em.PHI_D], x[18], x[19], x[20])
        self._eps_hat += x[em.EPS]
        self._nabla_hat += x[em.NABLA]
        self._eps_f = tuple(self._eps_hat.tolist())
        self._nabla_f = tuple(self._nabla_hat.tolist())
        self._alpha_hat += x[em.ALPHA]
        self._dk_hat += x[em.I_DK]
        self._dr.set_installation(rotation_matrix_from_rotvec(self._alpha_hat).T)
        self.x = np.zeros(em.N_STATES)

    # --- output -----------------------------------------------------------------------

    @property
    def nav(self) -> NavState:
        """The corrected SINS state."""
        return self._sins.state

    @property
    def dr(self) -> DRState:
        return self._dr.state

    def estimate(self) -> AlignerEstimate:
        sig = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        return AlignerEstimate(
            t=self._t_imu,
            phi_sigma=sig[em.PHI].copy(),
            alpha=self._alpha_hat.copy(),
            alpha_sigma=sig[em.ALPHA].copy(),
            dK=self._dk_hat,
            dK_sigma=float(sig[em.I_DK]),
            eps=self._eps_hat.copy(),
            eps_sigma=sig[em.EPS].copy(),
            nabla=self._nabla_hat.copy(),
            nabla_sigma=sig[em.NABLA].copy(),
            rejected=dict(self.rejected),
            nis={k: (self._nis_sum[k] / self._nis_n[k] if self._nis_n[k] else float("nan"))
                 for k in self._nis_sum},
        )
