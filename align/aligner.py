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
from align.dead_reckoning import (
    DeadReckoning,
    DRState,
    _dr_correct,
    _dr_step,
    _imu_velocity_m_f,
)
from align.earth import radii
from align.kalman import chi2_quantile, correct
from align.messages import BaroSample, ImuSample, SpeedSample
from align.rotations import exp_skew_f
from align.strapdown import NavState, Strapdown, _sins_correct, _sins_step
from compiled import jit

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
G0 = 9.80665


def _vec(x: tuple[float, float, float]) -> np.ndarray:
    return np.array(x, dtype=float)


# --- compiled steps (numba when align._kernels.ENABLED; plain Python otherwise) --------
# They work on the navigators' state arrays (layouts in align.strapdown and
# align.dead_reckoning) and on the aligner's own arrays:
# acc: T, sum dtheta_b (3), sum dv_b (3) of the compensated increments since the last
# filter step; est: the feedback so far, eps_hat (3), nabla_hat (3), alpha_hat (3), dK_hat.
_E_EPS, _E_NABLA, _E_ALPHA, _E_DK = 0, 3, 6, 9
_E_SIZE = 10


@jit
def _imu_step(
    s: np.ndarray, d: np.ndarray, p: np.ndarray, acc: np.ndarray, est: np.ndarray,
    ax: float, ay: float, az: float, ux: float, uy: float, uz: float, dt: float,
    speed: float,
) -> None:
    """One IMU interval: compensate the increments, run SINS and DR, accumulate.

    ``speed``: the raw aiding speed at the sensor point (0 before the first one), m/s;
    the DR uses it divided by ``1 + dK_hat``.
    """
    ax -= est[0] * dt
    ay -= est[1] * dt
    az -= est[2] * dt
    ux -= est[3] * dt
    uy -= est[4] * dt
    uz -= est[5] * dt
    _sins_step(s, ax, ay, az, ux, uy, uz, dt)
    _dr_step(d, p, ax, ay, az, speed / (1.0 + est[_E_DK]), dt)
    acc[0] += dt
    acc[1] += ax
    acc[2] += ay
    acc[3] += az
    acc[4] += ux
    acc[5] += uy
    acc[6] += uz


@jit
def _linearize(
    F: np.ndarray, G: np.ndarray, s: np.ndarray, d: np.ndarray, acc: np.ndarray,
    est: np.ndarray, speed: float, r_s: np.ndarray, r_i: np.ndarray, tau_dk: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """F and G at the current estimates and the interval means; see Aligner._predict.

    Returns ``(C_b_m, C_m_b, v_imu_m, lever_alpha, omega_nb_b, speed_compensated, f_n)``,
    the linearisation the measurement rows use.
    """
    T = acc[0]
    C = s[0:9].reshape((3, 3))
    v = s[9:12]
    lat, h = s[12], s[14]
    f_n = em._mv(C, acc[4:7] / T)
    w_ie, w_en, _, _, _ = em._rate_partials(lat, h, v)
    omega_nb_b = acc[1:4] / T - em._mv(C.T, w_ie + w_en)
    C_b_m = np.array(exp_skew_f(est[6], est[7], est[8])).reshape((3, 3))
    C_m_b = np.ascontiguousarray(C_b_m.T)
    omega_m = em._mv(C_b_m, omega_nb_b)
    spd = speed / (1.0 + est[_E_DK])
    v_imu_m = np.array(_imu_velocity_m_f(
        spd, (omega_m[0], omega_m[1], omega_m[2]), (r_s[0], r_s[1], r_s[2]),
        (r_i[0], r_i[1], r_i[2])))
    C_D = d[0:9].reshape((3, 3))
    v_dr_n = em._mv(C_D, em._mv(C_m_b, v_imu_m))
    lever = em._lever_arm_alpha_partial(omega_m, r_s, r_i)
    em.fill_F(F, C, v, lat, h, f_n, C_D, d[9], d[11], v_dr_n, v_imu_m, spd, C_m_b,
              tau_dk, lever)
    em.fill_G(G, C, C_D, d[9], d[11], C_m_b)
    return C_b_m, C_m_b, v_imu_m, lever, omega_nb_b, spd, f_n


@jit
def _feedback(
    x: np.ndarray, s: np.ndarray, d: np.ndarray, p: np.ndarray, est: np.ndarray
) -> None:
    """Closed loop: apply every estimate, then reset x to zero.

    SINS attitude, velocity, position; DR attitude, position; gyro and accelerometer
    compensation; installation (the DR's C_m_b follows) and scale factor.
    """
    _sins_correct(s, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
    _dr_correct(d, x[15], x[16], x[17], x[18], x[19], x[20])
    for i in range(6):  # eps 9:12, nabla 12:15
        est[_E_EPS + i] += x[9 + i]
    for i in range(3):
        est[_E_ALPHA + i] += x[21 + i]
    est[_E_DK] += x[em.I_DK]
    C_b_m = exp_skew_f(est[6], est[7], est[8])
    for i in range(3):  # the DR's parameter array starts with C_m_b = C_b_m^T
        for j in range(3):
            p[3 * i + j] = C_b_m[3 * j + i]
    x[:] = 0.0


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
    # the non-holonomic constraint's own error (measured on the project's car, trajectory 1:
    # lateral 0.003 m/s straight, vertical 0.018 m/s of body bounce correlated over ~0.5 s
    # plus a ride-pitch offset; in turns the rear slip angle, see constraint_sigmas)
    nhc_lateral_sigma: float = 0.02  # m/s
    nhc_vertical_sigma: float = 0.05  # m/s
    nhc_slip_gain: float = 0.004  # s^2/m: rear slip angle per lateral acceleration
    # Body squat on the suspension: the chassis pitches by gain * a_forward (rad; a_forward
    # the specific force along the vehicle axis, m/s^2), so the constraint's vertical
    # velocity is -gain * a_forward * V, removed before the update. A property of the car:
    # 0.00366 and 0.00361 rad/(m/s^2) fitted to the truth of trajectories 1 and 2 (the
    # constant 0.6' ride pitch is left to alpha_x). pitch_gain adds the model's uncertainty.
    nhc_squat_gain: float = 0.0036
    nhc_pitch_gain: float = 0.001
    # The frame in which the constraint holds moves a little against the chassis (ride
    # pitch with the drive force and grade, slip-angle yaw): a random walk on alpha,
    # rad/sqrt(s), lets the filter follow it instead of blaming the SINS attitude.
    installation_random_walk: float = 0.0
    # alpha_y (rotation about the direction of motion) is unobservable: it reaches the
    # measurements only through small lever-arm terms, which then pick up model errors
    # (its estimate wandered 6-24' on the paper's trajectories). Off: it is not updated.
    estimate_alpha_y: bool = False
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
        self._est = np.zeros(_E_SIZE)  # feedback so far, layout _E_*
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
        self._q = np.diag(em.Q_matrix(self._noise)).copy()  # Q is diagonal
        self._acc = np.zeros(7)  # T, sum dtheta_b (3), sum dv_b (3), compensated
        self._t_imu = float(initial_nav.t)
        self._imu_dt: float | None = None
        self._t_update = float(initial_nav.t)
        self._speed: float | None = None  # raw, last valid
        self._t_speed = -math.inf
        self._baro: BaroSample | None = None
        self._t_baro = -math.inf
        self._F = np.zeros((em.N_STATES, em.N_STATES))
        self._G = np.zeros((em.N_STATES, em.N_NOISE))
        self._GQGt = np.zeros((em.N_STATES, em.N_STATES))
        self.events: list[tuple[float, str]] = []
        self.rejections: list[tuple[float, str, float]] = []
        self.rejected: dict[str, int] = {"attitude": 0, "velocity": 0, "nhc": 0, "baro": 0}
        self._nis_sum: dict[str, float] = dict.fromkeys(self.rejected, 0.0)
        self._nis_n: dict[str, int] = dict.fromkeys(self.rejected, 0)
        self.faults: dict[str, int] = {}
        self._gates = {m: chi2_quantile(config.gate_probability, m) for m in (1, 2, 3)}
        self._work = np.zeros((4, em.N_STATES, em.N_STATES))  # scratch of the kernels
        self._lin: tuple = ()  # linearisation of the last _predict, for _update
        self._models = ms.measurement_models(config)  # the enabled ones, in update order
        self._rate_b = (0.0, 0.0, 0.0)  # latest IMU body rate, rad/s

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
        # the latest body rate, for lever arms at the update instant (the interval mean
        # lags body bounce at 1-2 Hz by half an update interval: ~0.02 m/s at 1.35 m)
        self._rate_b = (ax / dt, ay / dt, az / dt)
        sins, dr = self._sins, self._dr
        _imu_step(sins._s, dr._d, dr._p, self._acc, self._est, ax, ay, az, ux, uy, uz, dt,
                  0.0 if self._speed is None else self._speed)
        sins.advanced_to(s.t)
        dr.advanced_to(s.t)
        self._t_imu = float(s.t)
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
        T = float(acc[0])
        speed = 0.0 if self._speed is None else self._speed
        self._lin = _linearize(self._F, self._G, self._sins._s, self._dr._d, acc,
                               self._est, speed, self._r_s, self._r_i,
                               cfg.scale_factor_tau)
        if _kernels.ENABLED:
            GQGt = self._GQGt
            _kernels.noise_covariance(self._G, self._q, GQGt)
            _kernels.predict_covariance(self.P, self._F, GQGt, T, self._work)
        else:
            GQGt = self._G @ np.diag(self._q) @ self._G.T
            Phi, Qd = em.discretize(self._F, GQGt, T)
            self.P = Phi @ self.P @ Phi.T + Qd
        if cfg.installation_random_walk > 0.0:
            q = cfg.installation_random_walk**2 * T
            for i in range(em.ALPHA.start, em.ALPHA.stop):
                self.P[i, i] += q
        # the scale factor's Markov mean decays over the interval
        self._est[_E_DK] *= math.exp(-T / cfg.scale_factor_tau)
        acc[:] = 0.0
        self._t_update = t

    def _measurements(self, t: float) -> list[ms.Measurement | None]:
        """Each enabled model at the point of this update (None: unavailable)."""
        cfg = self.cfg
        C_b_m, C_m_b, _, _, _, speed, f_n = self._lin
        baro_height = None
        if cfg.use_baro and self._baro is not None and t - self._t_baro < 1.0:
            baro_height = self._baro.height
            self._baro = None
        nav = self._sins.state
        point = ms.linearization_point(
            t, nav.C_b_n, nav.v_n, nav.lat, nav.h, self._dr.state.C_b_n, C_b_m, C_m_b,
            speed, f_n, np.array(self._rate_b) - self._est[_E_EPS:_E_NABLA], self._r_s,
            self._r_i, speed_valid=self._speed is not None, baro_height=baro_height)
        return [model.measure(point) for model in self._models]

    def _update(self, t: float) -> None:
        """Sequential gated updates (each gated on the P left by the previous one), then
        the closed-loop feedback."""
        x, P = self.x, self.P
        for m in self._measurements(t):
            if m is None:
                continue
            if not self.cfg.estimate_alpha_y:
                m.H[:, em.ALPHA.start + 1] = 0.0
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
        _feedback(x, self._sins._s, self._dr._d, self._dr._p, self._est)
        self._sins.advanced_to(self._t_imu)  # corrected in place: drop the caches
        self._dr.advanced_to(self._t_imu)
        self.x = x  # zeroed in place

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
        est = self._est
        return AlignerEstimate(
            t=self._t_imu,
            phi_sigma=sig[em.PHI].copy(),
            alpha=est[_E_ALPHA:_E_DK].copy(),
            alpha_sigma=sig[em.ALPHA].copy(),
            dK=float(est[_E_DK]),
            dK_sigma=float(sig[em.I_DK]),
            eps=est[_E_EPS:_E_NABLA].copy(),
            eps_sigma=sig[em.EPS].copy(),
            nabla=est[_E_NABLA:_E_ALPHA].copy(),
            nabla_sigma=sig[em.NABLA].copy(),
            rejected=dict(self.rejected),
            nis={k: (self._nis_sum[k] / self._nis_n[k] if self._nis_n[k] else float("nan"))
                 for k in self._nis_sum},
        )
