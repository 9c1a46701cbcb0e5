"""The moving-base aligner: SINS + gyro/radar DR + 26-state Kalman filter, closed loop.

Feed sensor messages in time order (:meth:`Aligner.on_imu`, :meth:`on_speed`,
:meth:`on_baro`). The navigators run at the IMU rate; the filter predicts and updates at
``update_rate_hz`` with the increments accumulated in between, then feeds every estimate
back (SINS attitude, velocity, position; DR attitude, position; gyro and accelerometer
compensation; installation angles and scale factor of the speed conversion) and resets
those error states to zero. Faulty input (non-finite values, time stamps that do not
advance, IMU samples outside the sensor's range or at it, speed spikes) is detected,
counted, reported in :attr:`events` and skipped. Lost input is propagated through with
the covariance grown for what the missing data held: an IMU gap (or rejected samples) is
bridged with the next sample's rates and the attitude, velocity and position covariance
grown for the unknown motion over it (:func:`align.unmodelled_noise.add_imu_gap`);
through an aiding dropout the DR coasts on the SINS speed (never on the stale one) and
the speed-based measurements wait for fresh speeds. The one fault it raises on is an IMU
gap longer than ``max_imu_gap_s`` (:class:`ImuGapError`): no honest attitude survives it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from align import error_model as em
from align import kalman
from align import measurements as ms
from align import unmodelled_noise as unmodelled
from align.aligner_config import AlignerConfig, initial_covariance
from align.constraint_guard import ConstraintGuard
from align.dead_reckoning import DRState
from align.health import InnovationStats
from align.imu_runs import SPEED, accepted_ahead, baro_fault, regular_run, speed_fault
from align.kalman import chi2_quantile
from align.linearization import LinearizationPoint, linearization_point
from align.messages import BaroSample, ImuSample, SpeedSample
from align.navigator import Navigator
from align.rotations import rotation_matrix_from_rotvec
from align.strapdown import NavState
from align.units import DEG, G0


class ImuGapError(ValueError):
    """An IMU gap longer than ``AlignerConfig.max_imu_gap_s``: the message names its time
    and length."""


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
    baro_bias: float  # m, the barometer reads h + baro_bias
    baro_bias_sigma: float
    rejected: dict[str, int]
    nis: dict[str, float]  # mean NIS per measurement (accepted and rejected)
    # slides the constraint was left out in, its updates left out, lock-outs recovered
    constraint_events: dict[str, int]


class Aligner:
    """Closed-loop fine alignment on a moving base, one message at a time."""

    def __init__(self, config: AlignerConfig, initial_nav: NavState) -> None:
        self.cfg = config
        self._r_i = np.array(config.r_imu_m, dtype=float)
        self._r_s = np.array(config.r_sensor_m, dtype=float)
        self._navigator = Navigator(initial_nav, self._r_s, self._r_i)
        self.x = np.zeros(em.N_STATES)
        self.P = initial_covariance(config, initial_nav.lat, initial_nav.h)
        self._noise = em.NoiseModel(
            config.gyro_arw,
            config.accel_vrw,
            config.scale_factor_sigma,
            config.scale_factor_tau,
            config.speed_noise / math.sqrt(config.speed_rate_hz),
            config.baro_bias_sigma,
            config.baro_bias_tau,
        )
        self._q = np.diag(em.Q_matrix(self._noise)).copy()  # Q is diagonal
        self._t_imu = float(initial_nav.t)
        self._imu_dt: float | None = None
        self._t_update = float(initial_nav.t)
        self._speed: float | None = None  # raw, last valid
        self._t_speed = -math.inf
        self._baro: BaroSample | None = None
        self._t_baro = -math.inf
        self._baro_bias = 0.0  # m, estimate (closed loop: x[BARO] is its residual)
        self._F = np.zeros((em.N_STATES, em.N_STATES))
        self._G = np.zeros((em.N_STATES, em.N_NOISE))
        self._GQGt = np.zeros((em.N_STATES, em.N_STATES))
        self.events: list[tuple[float, str]] = []
        self.stats = InnovationStats(ms.MEASUREMENT_NAMES)  # NIS, test ratios, rejections
        self.faults: dict[str, int] = {}
        self._gates = {m: chi2_quantile(config.gate_probability, m) for m in (1, 2, 3)}
        self._work = np.zeros((4, em.N_STATES, em.N_STATES))  # scratch of the kernels
        self._lin: tuple = ()  # linearisation of the last _predict, for _update
        self._dr_turn_sum = [0.0, 0.0, 0.0]  # rad per ENU axis, see add_dr_turn
        self._models = ms.measurement_models(config)  # the enabled ones, in update order
        self._rate_b = (0.0, 0.0, 0.0)  # latest IMU body rate, rad/s
        self._n_skipped = 0  # IMU samples rejected since the last one used
        # a speed older than this is stale (at least 2.5 sample intervals)
        self._speed_timeout = max(config.speed_timeout_s, 2.5 / config.speed_rate_hz)
        # the filter steps when this much has passed since its last step, s
        self._update_interval = 1.0 / config.update_rate_hz - 1e-9
        self._speed_fresh = False  # a valid speed within the timeout, at the last IMU step
        self._dropout = False  # the aiding speed went stale and has not come back
        self._coast = 0.0  # raw speed the DR coasts on in a dropout: the SINS's, m/s
        self._speed_invalid = False  # the latest aiding sample was flagged invalid
        self._guard = ConstraintGuard(config, self.events)  # slides and lock-outs

    # --- input ------------------------------------------------------------------------

    def _fault(self, t: float, kind: str, text: str) -> None:
        self.faults[kind] = self.faults.get(kind, 0) + 1
        self.events.append((float(t), text))

    def on_speed(self, s: SpeedSample) -> None:
        """Aiding speed along y_m at the sensor point, m/s (radar or odometer). A sample
        the sensor flags invalid is counted and not used: from it on the speed is stale
        (the DR coasts, as through a dropout) until a valid sample arrives."""
        cfg = self.cfg
        kind = speed_fault(
            s, self._t_speed, self._speed, cfg.max_speed, cfg.max_speed_step, self._speed_timeout
        )
        if kind is None:
            self._speed = float(s.speed)
            self._t_speed = float(s.t)
            self._speed_invalid = False
        elif kind == "speed_invalid":
            self.faults[kind] = self.faults.get(kind, 0) + 1
            self._speed_invalid = True
        elif kind == "speed_nonfinite":
            self._fault(s.t, kind, "speed sample not finite: skipped")
        elif kind == "speed_time":
            self._fault(s.t, kind, f"speed time stamp {s.t} not after {self._t_speed}: skipped")
        else:
            self._fault(s.t, kind, f"speed spike {s.speed:.2f} m/s: skipped")

    def on_baro(self, b: BaroSample) -> None:
        kind = baro_fault(b, self._t_baro)
        if kind == "baro_nonfinite":
            self._fault(b.t, kind, "baro sample not finite: skipped")
        elif kind == "baro_time":
            self._fault(b.t, kind, "baro time stamp not advancing: skipped")
        else:
            self._baro = b
            self._t_baro = float(b.t)

    def on_aiding(self, msg: SpeedSample | BaroSample) -> None:
        """:meth:`on_speed` or :meth:`on_baro`, by the message's type."""
        if isinstance(msg, SpeedSample):
            self.on_speed(msg)
        else:
            self.on_baro(msg)

    def on_imu(self, s: ImuSample) -> None:
        """One IMU interval ending at ``s.t``: navigators, then the filter at its rate."""
        # plain floats: numpy calls on 3-vectors would dominate the per-sample cost
        ax, ay, az = np.asarray(s.dtheta_b, dtype=float).tolist()
        ux, uy, uz = np.asarray(s.dv_b, dtype=float).tolist()
        if not math.isfinite(s.t + ax + ay + az + ux + uy + uz):
            self._fault(s.t, "imu_nonfinite", "IMU sample not finite: skipped")
            self._n_skipped += 1
            return
        dt = s.t - self._t_imu
        if dt <= 0.0:
            self._fault(s.t, "imu_time", f"IMU time stamp {s.t} not after {self._t_imu}: skipped")
            return
        cfg = self.cfg
        # the increments cover one nominal interval; at (or beyond) the range: rejected
        cover = dt if self._imu_dt is None else min(dt, self._imu_dt)
        g_lim = cfg.gyro_range * cover * (1.0 - 1e-6)
        a_lim = cfg.accel_range * cover * (1.0 - 1e-6)
        if max(abs(ax), abs(ay), abs(az)) >= g_lim or max(abs(ux), abs(uy), abs(uz)) >= a_lim:
            self._fault(
                s.t,
                "imu_range",
                "IMU sample outside or at the sensor's range "
                f"(gyro {cfg.gyro_range / DEG:g} deg/s, accelerometer "
                f"{cfg.accel_range / G0:g} g): skipped",
            )
            self._n_skipped += 1
            return
        if self._imu_dt is None:
            self._imu_dt = dt
        elif dt > 1.5 * self._imu_dt:
            # the increments cover one nominal interval: hold them over the gap and grow
            # the covariance for what the missing samples held
            gap = dt - self._imu_dt
            if gap > cfg.max_imu_gap_s:
                raise ImuGapError(
                    f"IMU gap of {gap:.3f} s from t = {self._t_imu:.3f} s to t = "
                    f"{s.t:.3f} s: longer than max_imu_gap_s = {cfg.max_imu_gap_s:g} s, the "
                    "attitude cannot be bridged (restart the alignment after the gap)"
                )
            n_missing = round(dt / self._imu_dt) - 1
            if n_missing > self._n_skipped:
                self._fault(
                    s.t,
                    "imu_gap",
                    f"IMU gap of {dt:.4f} s ({n_missing} samples "
                    "missing): bridged with the next rates, covariance grown",
                )
            else:
                self.events.append(
                    (
                        float(s.t),
                        f"{n_missing} rejected IMU samples bridged "
                        "with the next rates, covariance grown",
                    )
                )
            k = dt / self._imu_dt
            ax, ay, az, ux, uy, uz = ax * k, ay * k, az * k, ux * k, uy * k, uz * k
            nav = self._navigator.nav
            unmodelled.add_imu_gap(self.P, gap, cfg.gap_angular_accel, cfg.gap_jerk, nav.lat, nav.h)
        else:
            # a slowly varying nominal interval (clock jitter) follows the data
            self._imu_dt += 0.01 * (dt - self._imu_dt)
        self._n_skipped = 0
        # the latest body rate, for lever arms at the update instant (the interval mean
        # lags body bounce at 1-2 Hz by half an update interval: ~0.02 m/s at 1.35 m)
        self._rate_b = (ax / dt, ay / dt, az / dt)
        fresh = (
            self._speed is not None
            and s.t - self._t_speed <= self._speed_timeout
            and not self._speed_invalid
        )
        if fresh != self._speed_fresh and self._speed is not None:
            if not fresh:
                self._fault(
                    s.t,
                    "speed_dropout",
                    ("aiding speed flagged invalid" if self._speed_invalid else "no aiding speed")
                    + f" since t = {self._t_speed:.2f} s: DR coasts on the SINS speed, speed "
                    "measurements skipped",
                )
                self._dropout = True
                self._coast = self._sins_speed_raw()
            elif self._dropout:
                self.events.append(
                    (float(s.t), "aiding speed back: DR and speed measurements resumed")
                )
                self._dropout = False
        self._speed_fresh = fresh
        # a stale speed is not integrated: the DR coasts on the SINS's speed along the
        # vehicle axis (held still, its navigation frame would turn against the SINS's
        # and break the 2" attitude difference within a minute)
        self._navigator.step(s.t, ax, ay, az, ux, uy, uz, self._speed if fresh else self._coast)
        self._t_imu = float(s.t)
        if s.t - self._t_update >= self._update_interval:
            self._filter_step(s.t)

    def on_imu_run(
        self,
        t: np.ndarray,
        dtheta_b: np.ndarray,
        dv_b: np.ndarray,
        aiding: Sequence[Sequence[SpeedSample | BaroSample]] | None = None,
    ) -> None:
        """The IMU samples ``t[k]`` (n,), ``dtheta_b[k]``, ``dv_b[k]`` (n, 3), each after
        the speed and barometer messages ``aiding[k]`` (None: no other message between
        them): :meth:`on_speed`, :meth:`on_baro` and :meth:`on_imu` in that order, to the
        bit, with the runs on the regular path (:func:`~align.imu_runs.regular_run`, every
        message in it accepted) in compiled calls."""
        t, dtheta_b, dv_b = (np.ascontiguousarray(a, dtype=float) for a in (t, dtheta_b, dv_b))
        cfg, k, n = self.cfg, 0, len(t)
        if aiding is not None and len(aiding) != n:
            raise ValueError(f"aiding: {len(aiding)} message lists for {n} IMU samples")
        while k < n:
            if aiding is not None:
                for msg in aiding[k]:
                    self.on_aiding(msg)
            end, due, imu_dt = k, False, self._imu_dt
            if imu_dt is not None:
                stop, speeds, baros = self._accepted_ahead(aiding, k, n)
                end, due, imu_dt = regular_run(
                    t,
                    dtheta_b,
                    dv_b,
                    k,
                    stop,
                    self._t_imu,
                    imu_dt,
                    cfg.gyro_range,
                    cfg.accel_range,
                    speeds,
                    self._speed_timeout,
                    self._speed_fresh,
                    self._t_update,
                    self._update_interval,
                )
            if end == k:  # a sample off the regular path: on_imu reports it
                self.on_imu(ImuSample(float(t[k]), dtheta_b[k], dv_b[k]))
                k += 1
                continue
            if aiding is not None and end - 1 > k:  # the messages the run took
                self._take_ahead(speeds[end - 1 - k], baros, end)
            if self._speed_fresh:
                raw = np.ascontiguousarray(speeds[: end - k, SPEED])
            else:
                raw = np.array([self._coast])  # held for the run
            self._navigator.run(t, dtheta_b, dv_b, k, end, raw)
            t_last = float(t[end - 1])
            dt = t_last - (float(t[end - 2]) if end - 1 > k else self._t_imu)
            ax, ay, az = dtheta_b[end - 1].tolist()
            self._rate_b = (ax / dt, ay / dt, az / dt)
            self._imu_dt, self._n_skipped, self._t_imu = imu_dt, 0, t_last
            k = end
            if due:
                self._filter_step(t_last)

    def _accepted_ahead(
        self, aiding: Sequence[Sequence[SpeedSample | BaroSample]] | None, k: int, n: int
    ) -> tuple[int, np.ndarray, list[tuple[int, BaroSample]]]:
        """:func:`~align.imu_runs.accepted_ahead` from the aligner's aiding state, no
        further than the filter's next step can be (a filter interval and two samples: a
        run stops there, and a long one is not scanned to its end at every step); nothing
        is taken yet. Without messages, one speed row that holds for the run."""
        known = self._speed is not None
        row = (
            self._t_speed,
            self._speed if known else 0.0,
            float(known),
            float(self._speed_invalid),
        )
        n = min(n, k + 2 + math.ceil(self._update_interval / self._imu_dt))
        if aiding is None:
            return n, np.array([row]), []
        cfg = self.cfg
        return accepted_ahead(
            aiding, k, n, row, self._t_baro, cfg.max_speed, cfg.max_speed_step, self._speed_timeout
        )

    def _take_ahead(self, speed: np.ndarray, baros: list[tuple[int, BaroSample]], end: int) -> None:
        """What :meth:`on_speed` and :meth:`on_baro` would have left after the accepted
        messages before sample ``end - 1``: the aiding ``speed`` state (a
        row of :meth:`_accepted_ahead`'s) and the latest barometer sample before ``end``."""
        t_speed, value, known, invalid = speed.tolist()
        self._t_speed, self._speed_invalid = t_speed, bool(invalid)
        self._speed = value if known else None
        for i, b in reversed(baros):
            if i < end:
                self._baro, self._t_baro = b, float(b.t)
                break

    # --- filter -----------------------------------------------------------------------

    def _filter_step(self, t: float) -> None:
        self._predict(t)
        self._update(t)

    def _predict(self, t: float) -> None:
        """Time update over the accumulated interval; linearisation kept for _update."""
        cfg = self.cfg
        nav = self._navigator
        T = nav.interval
        # through a dropout the DR coasts on the SINS speed: its error model with it
        if self._speed is not None and not self._speed_fresh:
            self._coast = self._sins_speed_raw()
        speed = self._speed if self._speed_fresh else self._coast
        self._lin = nav.linearize(self._F, self._G, speed, cfg.scale_factor_tau, cfg.baro_bias_tau)
        self.P = kalman.covariance_predict(
            self.P, self._F, self._G, self._q, T, self._work, self._GQGt
        )
        unmodelled.add_dr_turn(self.P, nav.dr_turn_bound(T), self._dr_turn_sum)
        if cfg.installation_random_walk > 0.0:
            q = cfg.installation_random_walk**2 * T
            for i in range(em.ALPHA.start, em.ALPHA.stop):
                self.P[i, i] += q
        if self._speed is not None and not self._speed_fresh:
            unmodelled.add_dr_coasting(self.P, T, nav.nav.lat, nav.nav.h)
        # the Markov states' means decay over the interval
        nav.end_interval(math.exp(-T / cfg.scale_factor_tau))
        self._baro_bias *= math.exp(-T / cfg.baro_bias_tau)
        self._t_update = t

    def _sins_speed_raw(self) -> float:
        """The SINS velocity along the vehicle axis y_m, as the aiding sensor would read it
        (times ``1 + dK``; the lever arm's omega x r left out), m/s."""
        nav, c = self._navigator.nav, self._navigator.compensation
        v_m = rotation_matrix_from_rotvec(c.alpha) @ (nav.C_b_n.T @ nav.v_n)
        return float(v_m[1]) * (1.0 + c.dK)

    def _measurements(self, t: float) -> tuple[LinearizationPoint, list[ms.Measurement | None]]:
        """The point of this update and each enabled model at it (None: unavailable)."""
        cfg = self.cfg
        C_b_m, C_m_b, _, _, _, speed, f_n = self._lin
        baro_height = None
        if cfg.use_baro and self._baro is not None and t - self._t_baro < 1.0:
            baro_height = self._baro.height - self._baro_bias
            self._baro = None
        nav = self._navigator.nav
        if not self._speed_fresh:
            # no (fresh) aiding speed: the constraint's noise model takes the SINS speed
            # along the vehicle axis; the speed-based measurements are skipped
            speed = float((C_b_m @ (nav.C_b_n.T @ nav.v_n))[1]) if self._speed is not None else 0.0
        point = linearization_point(
            t,
            nav.C_b_n,
            nav.v_n,
            nav.lat,
            nav.h,
            self._navigator.dr_state.C_b_n,
            C_b_m,
            C_m_b,
            speed,
            f_n,
            self._navigator.rate_less_drift(self._rate_b),
            self._r_s,
            self._r_i,
            speed_valid=self._speed_fresh,
            baro_height=baro_height,
        )
        return point, [model.measure(point) for model in self._models]

    def _update(self, t: float) -> None:
        """Sequential gated updates (each gated on the P left by the previous one), then
        the closed-loop feedback."""
        x, P = self.x, self.P
        point, measurements = self._measurements(t)
        for m in measurements:
            if m is None:
                continue
            if not self.cfg.estimate_alpha_y:
                m.H[:, em.ALPHA.start + 1] = 0.0
            if m.name == "nhc":
                if self._guard.leave_out(point, m, x, P):
                    continue
                m = self._guard.correlated(point, m)
            gate = self._gates.get(m.z.size)
            applied_gate = gate if self.cfg.gating else None
            x, P, nis, status = kalman.joseph_update(x, P, m.z, m.H, m.R, applied_gate, self._work)
            accepted = status == 0
            if status == 2:
                self._fault(t, "numerical", f"{m.name}: innovation covariance not PD: skipped")
                continue
            self.stats.add(t, m.name, nis, gate, accepted)
            if m.name == "nhc":
                x, P = self._guard.after_update(point, m, x, P, accepted, self._work)
        self.P = P
        self._feedback(x)

    @property
    def constraint_events(self) -> dict[str, int]:
        """Slides the constraint was left out in, its updates left out, lock-outs."""
        return dict(self._guard.counts)

    def _feedback(self, x: np.ndarray) -> None:
        self._baro_bias += float(x[em.I_BARO])
        self._navigator.correct(x)
        self.x = x  # zeroed in place

    # --- output -----------------------------------------------------------------------

    @property
    def nav(self) -> NavState:
        """The corrected SINS state."""
        return self._navigator.nav

    @property
    def dr(self) -> DRState:
        return self._navigator.dr_state

    @property
    def navigator(self) -> Navigator:
        """The SINS + DR pair the filter corrects (read-only use)."""
        return self._navigator

    def estimate(self) -> AlignerEstimate:
        sig = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        est = self._navigator.compensation
        return AlignerEstimate(
            t=self._t_imu,
            phi_sigma=sig[em.PHI].copy(),
            alpha=est.alpha,
            alpha_sigma=sig[em.ALPHA].copy(),
            dK=est.dK,
            dK_sigma=float(sig[em.I_DK]),
            eps=est.eps,
            eps_sigma=sig[em.EPS].copy(),
            nabla=est.nabla,
            nabla_sigma=sig[em.NABLA].copy(),
            baro_bias=self._baro_bias,
            baro_bias_sigma=float(sig[em.I_BARO]),
            rejected=dict(self.stats.rejected),
            constraint_events=self.constraint_events,
            nis=self.stats.mean_nis(),
        )
