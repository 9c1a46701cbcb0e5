"""The navigator: SINS and gyro/radar dead reckoning on one IMU stream, with the
closed-loop compensation the filter feeds back.

:class:`Navigator` owns a :class:`~align.strapdown.Strapdown`, a
:class:`~align.dead_reckoning.DeadReckoning`, the sensor compensation estimated so far
(:class:`Compensation`: gyro drift, accelerometer bias, installation angles, scale
factor) and the sums of the compensated increments since the last filter step
(:class:`Interval`). Per IMU sample one compiled call (:meth:`Navigator.step`)
compensates the increments, advances both navigators and accumulates; the filter reads
the linearisation point (:meth:`Navigator.linearize`) and feeds its estimates back
(:meth:`Navigator.correct`). Everything outside sees read-only snapshots (:attr:`nav`,
:attr:`dr_state`, :attr:`compensation`); the records are private to the kernels here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from align import error_model as em
from align.dead_reckoning import (
    DR_PARAMS_VIEW,
    DR_VIEW,
    DeadReckoning,
    DRState,
    _dr_correct,
    _dr_step,
    _imu_velocity_m_f,
    transport_turn_bound_f,
)
from align.rotations import exp_skew_f
from align.strapdown import SINS_VIEW, NavState, Strapdown, _sins_correct, _sins_step
from compiled import fields, jit, new_record, record_view


@dataclass(frozen=True)
class Compensation:
    """The feedback applied so far (closed loop), SI units.

    eps    (3,) rad/s, gyro drift removed from the gyro increments, b
    nabla  (3,) m/s^2, accelerometer bias removed from the velocity increments, b
    alpha  (3,) rad, installation angles of b against m, ``C_b_m = exp([alpha x])``
    dK     radar (or odometer) scale factor: the DR uses ``speed / (1 + dK)``

    Also the field list of the compensation record (:func:`compiled.record_dtype`).
    """

    eps: np.ndarray = field(metadata={"shape": (3,)})
    nabla: np.ndarray = field(metadata={"shape": (3,)})
    alpha: np.ndarray = field(metadata={"shape": (3,)})
    dK: float


@dataclass(frozen=True)
class Interval:
    """Fields of the accumulator record: the ``duration`` (s) of the interval since the
    last filter step and the sums of the compensated increments over it, ``dtheta``
    (rad) and ``dv`` (m/s), b. (Not ``T``: records have the transpose attribute.)"""

    duration: float
    dtheta: np.ndarray = field(metadata={"shape": (3,)})
    dv: np.ndarray = field(metadata={"shape": (3,)})


_COMP = record_view(Compensation)
_INTERVAL = record_view(Interval)


# --- compiled steps (numba when compiled.ENABLED; plain Python otherwise) -------------


@jit
def _navigator_step(
    sins: np.ndarray,
    dr: np.ndarray,
    dr_params: np.ndarray,
    acc: np.ndarray,
    comp: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    ux: float,
    uy: float,
    uz: float,
    dt: float,
    speed: float,
) -> None:
    """One IMU interval: compensate the increments, run SINS and DR, accumulate.

    ``speed``: the raw aiding speed at the sensor point (0 before the first one), m/s;
    the DR uses it divided by ``1 + dK``.
    """
    c = comp.view(_COMP)[0]
    a = acc.view(_INTERVAL)[0]
    eps, nabla = c.eps, c.nabla
    ax -= eps[0] * dt
    ay -= eps[1] * dt
    az -= eps[2] * dt
    ux -= nabla[0] * dt
    uy -= nabla[1] * dt
    uz -= nabla[2] * dt
    _sins_step(sins, ax, ay, az, ux, uy, uz, dt)
    _dr_step(dr, dr_params, ax, ay, az, speed / (1.0 + c.dK), dt)
    a.duration += dt
    th, dv = a.dtheta, a.dv
    th[0] += ax
    th[1] += ay
    th[2] += az
    dv[0] += ux
    dv[1] += uy
    dv[2] += uz


@jit
def _navigator_run(
    sins: np.ndarray,
    dr: np.ndarray,
    dr_params: np.ndarray,
    acc: np.ndarray,
    comp: np.ndarray,
    t: np.ndarray,
    dtheta: np.ndarray,
    dv: np.ndarray,
    k0: int,
    k1: int,
    t_prev: float,
    speeds: np.ndarray,
) -> None:
    """:func:`_navigator_step` for the samples ``k0 .. k1 - 1`` of ``t`` (n,), ``dtheta``,
    ``dv`` (n, 3), the first interval from ``t_prev``, with the raw aiding speed each
    sample sees, ``speeds[k - k0]`` (the last one for the samples beyond)."""
    last = speeds.shape[0] - 1
    for k in range(k0, k1):
        _navigator_step(
            sins,
            dr,
            dr_params,
            acc,
            comp,
            dtheta[k, 0],
            dtheta[k, 1],
            dtheta[k, 2],
            dv[k, 0],
            dv[k, 1],
            dv[k, 2],
            t[k] - t_prev,
            speeds[min(k - k0, last)],
        )
        t_prev = t[k]


@jit
def interval_mean_specific_force_n(
    C_b_n_end: np.ndarray, dtheta_b: np.ndarray, dv_b: np.ndarray, T: float
) -> np.ndarray:
    """The mean specific force of a filter interval in n, m/s^2 (3,), from its summed
    body-frame increments ``dtheta_b`` (rad) and ``dv_b`` (m/s) over ``T`` (s) and the
    attitude at its end: ``C_b_n_end (dv_b - dtheta_b x dv_b / 2) / T``, the velocity
    increment turned back to the mid-interval body axes before it goes to n.

    ``C_b_n_end dv_b / T`` alone lags the body's turn by half the interval: 5 deg in a spin
    at 100 deg/s between 10 Hz updates, which turns a sideways 0.9 g by 5 deg (0.08 g of it
    along the car) in F's tilt and heading coupling (``f_n x``): on the nervous driver's spins
    of trajectory 3 the covariance then credited the heading, the tilt and the lateral
    accelerometer bias with information they did not have.
    """
    dv_mid = dv_b - 0.5 * em._mv(em._skew(dtheta_b), dv_b)
    return em._mv(C_b_n_end, dv_mid / T)


@jit
def _linearize(
    F: np.ndarray,
    G: np.ndarray,
    sins: np.ndarray,
    dr: np.ndarray,
    acc: np.ndarray,
    comp: np.ndarray,
    speed: float,
    r_s: np.ndarray,
    r_i: np.ndarray,
    tau_dk: float,
    tau_baro: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """F and G at the current estimates and the interval means; see Navigator.linearize.

    Returns ``(C_b_m, C_m_b, v_imu_m, lever_alpha, omega_nb_b, speed_compensated, f_n)``.
    """
    s, d = sins.view(SINS_VIEW)[0], dr.view(DR_VIEW)[0]
    a, c = acc.view(_INTERVAL)[0], comp.view(_COMP)[0]
    T = a.duration
    C = s.C.reshape((3, 3))
    v = s.v
    lat, h = s.lat, s.h
    f_n = interval_mean_specific_force_n(C, a.dtheta, a.dv, T)
    w_ie, w_en, _, _, _ = em._rate_partials(lat, h, v)
    omega_nb_b = a.dtheta / T - em._mv(C.T, w_ie + w_en)
    al = c.alpha
    C_b_m = np.array(exp_skew_f(al[0], al[1], al[2])).reshape((3, 3))
    C_m_b = np.ascontiguousarray(C_b_m.T)
    omega_m = em._mv(C_b_m, omega_nb_b)
    spd = speed / (1.0 + c.dK)
    v_imu_m = np.array(
        _imu_velocity_m_f(
            spd,
            (omega_m[0], omega_m[1], omega_m[2]),
            (r_s[0], r_s[1], r_s[2]),
            (r_i[0], r_i[1], r_i[2]),
        )
    )
    C_D = d.C.reshape((3, 3))
    v_dr_n = em._mv(C_D, em._mv(C_m_b, v_imu_m))
    lever = em._lever_arm_alpha_partial(omega_m, r_s, r_i)
    em.fill_F(
        F, C, v, lat, h, f_n, C_D, d.lat, d.h, v_dr_n, v_imu_m, spd, C_m_b, tau_dk, lever, tau_baro
    )
    em.fill_G(G, C, C_D, d.lat, d.h, C_m_b)
    return C_b_m, C_m_b, v_imu_m, lever, omega_nb_b, spd, f_n


@jit
def _dr_turn_bound(sins: np.ndarray, dr: np.ndarray, T: float) -> tuple[float, float, float]:
    """:func:`~align.dead_reckoning.transport_turn_bound_f` of the SINS-minus-DR velocity
    over ``T`` s, at the SINS position."""
    s, d = sins.view(SINS_VIEW)[0], dr.view(DR_VIEW)[0]
    return transport_turn_bound_f(s.v[0] - d.v[0], s.v[1] - d.v[1], s.lat, s.h, T)


@jit
def _feedback(
    x: np.ndarray,
    sins: np.ndarray,
    dr: np.ndarray,
    dr_params: np.ndarray,
    comp: np.ndarray,
) -> None:
    """Closed loop: apply every estimate of the error state x (26,), then reset x (the
    barometer bias, not the navigator's, is taken by the aligner before).

    SINS attitude, velocity, position; DR attitude, position; gyro and accelerometer
    compensation; installation (the DR's C_m_b follows) and scale factor.
    """
    _sins_correct(sins, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
    _dr_correct(dr, x[15], x[16], x[17], x[18], x[19], x[20])
    c = comp.view(_COMP)[0]
    eps, nabla, alpha = c.eps, c.nabla, c.alpha
    for i in range(3):  # eps 9:12, nabla 12:15, alpha 21:24
        eps[i] += x[9 + i]
    for i in range(3):
        nabla[i] += x[12 + i]
    for i in range(3):
        alpha[i] += x[21 + i]
    c.dK += x[em.I_DK]
    C_b_m = exp_skew_f(alpha[0], alpha[1], alpha[2])
    m = dr_params.view(DR_PARAMS_VIEW)[0].C_m_b
    for i in range(3):  # C_m_b = C_b_m^T
        for j in range(3):
            m[3 * i + j] = C_b_m[3 * j + i]
    x[:] = 0.0


class Navigator:
    """SINS + DR on one IMU stream, with the compensation the filter feeds back.

    initial_nav : the SINS start state; the DR starts from its attitude and position
    r_sensor_m, r_imu_m : (3,) m, radar and IMU lever arms from the rear-axle centre, m
    """

    __slots__ = ("_acc", "_acc_f", "_comp", "_comp_f", "_dr", "_r_i", "_r_s", "_sins", "_t")

    def __init__(self, initial_nav: NavState, r_sensor_m: np.ndarray, r_imu_m: np.ndarray) -> None:
        self._sins = Strapdown(initial_nav)
        self._r_s = np.array(r_sensor_m, dtype=float)
        self._r_i = np.array(r_imu_m, dtype=float)
        self._dr = DeadReckoning(
            DRState(
                initial_nav.t,
                np.array(initial_nav.C_b_n, dtype=float),
                initial_nav.lat,
                initial_nav.lon,
                initial_nav.h,
            ),
            np.eye(3),
            self._r_s,
            self._r_i,
        )
        self._comp = new_record(Compensation)
        self._acc = new_record(Interval)
        self._comp_f, self._acc_f = fields(self._comp, Compensation), fields(self._acc, Interval)
        self._t = float(initial_nav.t)

    # --- per sample ---------------------------------------------------------------------

    def step(
        self,
        t: float,
        ax: float,
        ay: float,
        az: float,
        ux: float,
        uy: float,
        uz: float,
        speed: float,
    ) -> None:
        """The raw increments over (self.t, t] (gyro ax..az rad, accelerometer ux..uz m/s,
        b) with the raw aiding speed at t (m/s, 0 before the first): compensate, advance
        SINS and DR, accumulate."""
        _navigator_step(
            self._sins.record,
            self._dr.record,
            self._dr.params,
            self._acc,
            self._comp,
            ax,
            ay,
            az,
            ux,
            uy,
            uz,
            t - self._t,
            speed,
        )
        self._t = t
        self._sins.advanced_to(t)
        self._dr.advanced_to(t)

    def run(
        self,
        t: np.ndarray,
        dtheta: np.ndarray,
        dv: np.ndarray,
        k0: int,
        k1: int,
        speeds: np.ndarray,
    ) -> None:
        """:meth:`step` for each of the samples ``k0 .. k1 - 1`` of ``t`` (n,) s,
        ``dtheta`` (n, 3) rad and ``dv`` (n, 3) m/s (float64, C order), with the raw
        aiding speed each sample sees, ``speeds[k - k0]`` m/s (the last one holds for the
        samples beyond), in one compiled call."""
        if k1 <= k0:
            return
        _navigator_run(
            self._sins.record,
            self._dr.record,
            self._dr.params,
            self._acc,
            self._comp,
            t,
            dtheta,
            dv,
            k0,
            k1,
            self._t,
            speeds,
        )
        self._t = float(t[k1 - 1])
        self._sins.advanced_to(self._t)
        self._dr.advanced_to(self._t)

    # --- at the filter rate ---------------------------------------------------------------

    @property
    def interval(self) -> float:
        """Length of the interval accumulated since :meth:`end_interval`, s."""
        return float(self._acc_f.duration)

    def linearize(
        self,
        F: np.ndarray,
        G: np.ndarray,
        speed: float,
        tau_dk: float,
        tau_baro: float = math.inf,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Fill the error model's F (26, 26) and G (26, 9) at the current states and the
        interval means (raw aiding ``speed``, time constants of the scale factor
        ``tau_dk`` and of the barometer bias ``tau_baro``, s).

        Returns ``(C_b_m, C_m_b, v_imu_m, lever_alpha, omega_nb_b, speed_compensated,
        f_n)``, the linearisation the measurement models use.
        """
        return _linearize(
            F,
            G,
            self._sins.record,
            self._dr.record,
            self._acc,
            self._comp,
            speed,
            self._r_s,
            self._r_i,
            tau_dk,
            tau_baro,
        )

    def dr_turn_bound(self, T: float) -> tuple[float, float, float]:
        """|Turn| per ENU axis (rad) that the DR's frame takes over ``T`` s from the
        SINS-minus-DR velocity (:func:`~align.dead_reckoning.transport_turn_bound`)."""
        return _dr_turn_bound(self._sins.record, self._dr.record, T)

    def end_interval(self, dK_decay: float = 1.0) -> None:
        """Start a new accumulation interval; the scale-factor estimate is multiplied by
        ``dK_decay`` (its Markov mean decays over the interval)."""
        self._comp_f.dK *= dK_decay
        self._acc_f.duration = 0.0
        self._acc_f.dtheta[:] = 0.0
        self._acc_f.dv[:] = 0.0

    def correct(self, x: np.ndarray) -> None:
        """Closed-loop feedback of the 26-state error estimate x (layout
        :mod:`align.error_model`, errors computed minus true, residuals of the
        compensation): SINS, DR, compensation; x is reset to zero in place."""
        _feedback(x, self._sins.record, self._dr.record, self._dr.params, self._comp)
        self._sins.advanced_to(self._t)  # corrected in place: drop the caches
        self._dr.advanced_to(self._t)

    # --- read-only snapshots ------------------------------------------------------------

    @property
    def t(self) -> float:
        return self._t

    @property
    def sins(self) -> Strapdown:
        """The SINS (read its ``state``; the navigator advances and corrects it)."""
        return self._sins

    @property
    def dr(self) -> DeadReckoning:
        """The dead reckoning (read its ``state``; the navigator advances it)."""
        return self._dr

    @property
    def nav(self) -> NavState:
        """The corrected SINS state."""
        return self._sins.state

    @property
    def dr_state(self) -> DRState:
        return self._dr.state

    def rate_less_drift(self, rate_b: tuple[float, float, float]) -> np.ndarray:
        """The body rate ``rate_b`` (rad/s) less the gyro drift estimate, (3,) (a new
        array; no snapshot of the whole compensation)."""
        return np.array(rate_b) - self._comp_f.eps

    @property
    def compensation(self) -> Compensation:
        """A copy of the compensation applied so far."""
        c = self._comp_f
        return Compensation(c.eps.copy(), c.nabla.copy(), c.alpha.copy(), float(c.dK))
