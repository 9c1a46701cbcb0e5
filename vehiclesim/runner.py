"""The live loop: physics step -> truth -> sensors -> aligner -> logs and recording.

One run is a pure function of the scenario and its seed. The master seed is split with
``numpy.random.SeedSequence`` into independent streams: physics (terrain roughness),
sensors, and the coarse-alignment draw. The aligner sees only sensor messages; the truth
is used here, after the fact, to score it (``alignment.csv``, ``summary.json``).

Outputs in ``out_dir``: ``recording.rrd`` (streamed from the first step), sensor logs and
``truth.csv`` in the :mod:`align.logs` format, ``truth_physics.npz`` (every physics step,
all truth columns), ``alignment.csv`` (one row per filter update, columns
:data:`ALIGNMENT_COLUMNS`), ``summary.json`` (written atomically).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from align.aligner import Aligner, AlignerConfig, AlignerEstimate
from align.coarse import perturbed_attitude
from align.earth import OMEGA_IE, radii
from align.logs import CsvStreamWriter, LogWriter, make_metadata, read_sensor_log
from align.messages import BaroSample, ImuSample, SpeedSample
from align.rotations import quat_from_rotation_matrix, rotvec_from_rotation_matrix
from align.strapdown import NavState
from vehiclesim.scenario import Scenario
from vehiclesim.sensors.suite import SensorSuite, TrueSensorErrors
from vehiclesim.output.summary import build_summary, write_json_atomic
from vehiclesim.truth.builder import (
    TruthBuilder,
    TruthLog,
    TruthRow,
    sensor_log_truth_values,
    truth_log_from_npz,
    truth_rows,
)
from vehiclesim.truth.types import WHEEL_NAMES, ChassisState

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
G0 = 9.80665
RADPS_TO_DEGPH = 180.0 / math.pi * 3600.0
MPS2_TO_UG = 1e6 / G0

ALIGNMENT_COLUMNS: tuple[str, ...] = (
    ("t", "err_e", "err_n", "err_u", "sigma_e", "sigma_n", "sigma_u")
    + tuple(f"alpha_{a}" for a in "xyz")
    + tuple(f"alpha_sigma_{a}" for a in "xyz")
    + tuple(f"alpha_true_{a}" for a in "xyz")
    + ("dk", "dk_sigma", "dk_true")
    + tuple(f"eps_{a}" for a in "xyz")
    + tuple(f"eps_sigma_{a}" for a in "xyz")
    + tuple(f"eps_true_{a}" for a in "xyz")
    + tuple(f"nabla_{a}" for a in "xyz")
    + tuple(f"nabla_sigma_{a}" for a in "xyz")
    + tuple(f"nabla_true_{a}" for a in "xyz")
    + ("rejected_total",)
    + ("p_ee", "p_nn", "p_uu", "p_en", "p_eu", "p_nu")
)
"""``alignment.csv``: angles arcmin, eps deg/h, nabla micro-g, dk dimensionless; the
``err_*`` are the true residual SINS attitude errors E, N, U (NaN without truth); ``p_*``
the filter's attitude covariance block (arcmin^2), for NEES."""

ProgressFn = Callable[[float, float, float, np.ndarray | None], None]


# --- pure helpers ---------------------------------------------------------------------


def misalignment_rad(C_b_n_true: np.ndarray, C_b_n_est: np.ndarray) -> np.ndarray:
    """phi (3,) E, N, U of the estimate against the truth: ``C_est = (I - [phi x]) C_true``."""
    return rotvec_from_rotation_matrix(C_b_n_true @ C_b_n_est.T)


def aligner_config(scenario: Scenario) -> AlignerConfig:
    """The filter's model of the sensors: the scenario's sigmas (the belief, not the drawn
    truth), lever arms from the scenario, switches from ``[alignment]``."""
    s, a = scenario.sensors, scenario.alignment
    odometer = a.aiding == "odometer"
    speed = s.odometer if odometer else s.radar
    return AlignerConfig(
        gyro_drift_sigma=max(s.imu.gyro_bias_sigma_deg_per_h, 1e-4) * DEG / 3600.0,
        gyro_arw=max(s.imu.gyro_arw_deg_per_sqrt_h, 1e-5) * DEG / 60.0,
        accel_bias_sigma=max(s.imu.accel_bias_sigma_g, 1e-6) * G0,
        accel_vrw=max(s.imu.accel_vrw_g_per_sqrt_hz, 1e-7) * G0,
        speed_noise=max(speed.noise_mps, 0.01),
        speed_rate_hz=float(speed.rate_hz),
        scale_factor_sigma=max(speed.scale_factor_sigma, 1e-5),
        scale_factor_tau=s.radar.scale_factor_correlation_s if not odometer else 1e5,
        attitude_sigma=_initial_attitude_sigma(scenario),
        position_sigma=max(a.initial_position_error_m, 1.0),
        baro_noise=max(s.baro.noise_m, 0.05),
        baro_bias_sigma=s.baro.bias_sigma_m,
        r_imu_m=tuple(s.imu.lever_arm_m),
        r_sensor_m=(0.0, 0.0, 0.0) if odometer else tuple(s.radar.lever_arm_m),
        use_attitude_difference=a.use_attitude_difference,
        use_velocity_difference=a.use_velocity_difference,
        use_nhc=a.use_nhc,
        use_baro=a.use_baro,
        gate_probability=a.gate_probability,
        update_rate_hz=a.update_rate_hz,
        aiding=a.aiding,
    )


def _initial_attitude_sigma(scenario: Scenario) -> tuple[float, float, float]:
    """E, N, U sigma (rad) of the coarse attitude the fine alignment starts from.

    Given coarse error: its size. Static coarse alignment: its own accuracy, level
    ~ accelerometer bias / g, heading ~ (gyro drift + ARW over the period) /
    (omega_ie cos L), doubled for margin -- a 1 deg prior on an 8' heading lets the
    first few radar-noise innovations tilt the SINS by ~10'.
    """
    a, imu = scenario.alignment, scenario.sensors.imu
    if a.coarse == "given":
        return tuple(max(abs(x), 0.05) * DEG for x in a.initial_attitude_error_deg)
    level = 2.0 * max(imu.accel_bias_sigma_g, 1e-5) + 2.0 * imu.accel_vrw_g_per_sqrt_hz / \
        math.sqrt(a.coarse_duration_s)
    drift = (max(imu.gyro_bias_sigma_deg_per_h, 1e-3) + imu.gyro_arw_deg_per_sqrt_h
             * 60.0 / math.sqrt(a.coarse_duration_s)) * DEG / 3600.0
    heading = 2.0 * drift / (OMEGA_IE * math.cos(math.radians(scenario.origin.lat_deg)))
    return (level, level, min(heading, math.pi / 2))


def coarse_given(scenario: Scenario, row: TruthRow, rng: np.random.Generator) -> NavState:
    """The paper's protocol: the truth at the IMU, attitude rotated by the configured
    coarse error about E, N, U, horizontal position off by the configured distance in a
    seeded random direction, velocity exact (the car stands still)."""
    a = scenario.alignment
    phi = np.asarray(a.initial_attitude_error_deg, dtype=float) * DEG
    C_b_n = perturbed_attitude(row.C_b_n, phi)
    bearing = rng.uniform(0.0, 2.0 * math.pi)
    d_e = a.initial_position_error_m * math.sin(bearing)
    d_n = a.initial_position_error_m * math.cos(bearing)
    R_M, R_N = radii(row.imu_lat)
    return NavState(
        t=row.t,
        C_b_n=C_b_n,
        v_n=np.array(row.imu_v_n, dtype=float),
        lat=row.imu_lat + d_n / (R_M + row.imu_h),
        lon=row.imu_lon + d_e / ((R_N + row.imu_h) * math.cos(row.imu_lat)),
        h=row.imu_h,
    )


def coarse_static(samples: list[ImuSample], origin_deg: dict[str, float]) -> NavState:
    """The analytic coarse alignment on IMU samples taken at rest (gravity + Earth rate),
    at rest (v = 0) at the given origin (``lat_deg``, ``lon_deg``, ``h_m``: the position a
    user would enter); the fine alignment starts at the last sample's time. Used live and
    on a log, so both start identically."""
    from align.coarse import coarse_align

    if len(samples) < 2:
        raise ValueError("static coarse alignment needs at least two IMU samples")
    lat = math.radians(origin_deg["lat_deg"])
    return NavState(samples[-1].t, coarse_align(samples, lat), np.zeros(3), lat,
                    math.radians(origin_deg["lon_deg"]), float(origin_deg["h_m"]))


def local_xy(lat: float, lon: float, h: float, origin: tuple[float, float, float]) -> np.ndarray:
    """Geodetic -> flat world (E, N, U) about the origin, for drawing paths in one frame."""
    lat0, lon0, h0 = origin
    R_M, R_N = radii(lat0)
    return np.array(
        [(lon - lon0) * (R_N + h0) * math.cos(lat0), (lat - lat0) * (R_M + h0), h - h0]
    )


@dataclass
class _TrueValues:
    """What the sensors really had, in the aligner's units (rad, rad/s, m/s^2)."""

    alpha: np.ndarray
    eps: np.ndarray
    nabla: np.ndarray

    @classmethod
    def from_errors(cls, errors: TrueSensorErrors) -> _TrueValues:
        return cls(
            np.asarray(errors.installation_rad, dtype=float),
            np.asarray(errors.imu.gyro_bias_b, dtype=float),
            np.asarray(errors.imu.accel_bias_b, dtype=float),
        )


def alignment_row(
    est: AlignerEstimate,
    err: np.ndarray | None,
    true: _TrueValues | None,
    dk_true: float | None,
    P_phi: np.ndarray,
) -> list[float]:
    """One ``alignment.csv`` row (units of :data:`ALIGNMENT_COLUMNS`)."""
    nan3 = [math.nan] * 3
    am = 1.0 / ARCMIN
    return [
        est.t,
        *((err * am).tolist() if err is not None else nan3),
        *(est.phi_sigma * am).tolist(),
        *(est.alpha * am).tolist(),
        *(est.alpha_sigma * am).tolist(),
        *((true.alpha * am).tolist() if true is not None else nan3),
        est.dK, est.dK_sigma, math.nan if dk_true is None else dk_true,
        *(est.eps * RADPS_TO_DEGPH).tolist(),
        *(est.eps_sigma * RADPS_TO_DEGPH).tolist(),
        *((true.eps * RADPS_TO_DEGPH).tolist() if true is not None else nan3),
        *(est.nabla * MPS2_TO_UG).tolist(),
        *(est.nabla_sigma * MPS2_TO_UG).tolist(),
        *((true.nabla * MPS2_TO_UG).tolist() if true is not None else nan3),
        float(sum(est.rejected.values())),
        *(np.array([P_phi[0, 0], P_phi[1, 1], P_phi[2, 2], P_phi[0, 1], P_phi[0, 2], P_phi[1, 2]])
          * am**2).tolist(),
    ]


# --- the live loop ----------------------------------------------------------------------


def _physics_source(scenario: Scenario, seed_seq: np.random.SeedSequence) -> tuple[
    Iterator[ChassisState], Any
]:
    from vehiclesim.physics.simulation import PhysicsSim

    sim = PhysicsSim(scenario, int(seed_seq.generate_state(1)[0]))
    first = sim.settle()

    def states() -> Iterator[ChassisState]:
        yield first
        while True:
            yield sim.step()

    return states(), sim


Row = tuple[TruthRow, np.ndarray, np.ndarray]  # truth, world position, C_m_w


def _built_rows(states: Iterable[ChassisState], builder: TruthBuilder) -> Iterator[Row]:
    for state in states:
        yield builder.step(state), state.p_w, state.C_m_w


def _replayed_rows(path: str | Path, origin: tuple[float, float, float]) -> Iterator[Row]:
    for row in truth_rows(truth_log_from_npz(path)):
        yield row, local_xy(row.lat, row.lon, row.h, origin), row.C_m_n


class _Scalars:
    """Collects the recording's plot values for one filter update (entity -> value)."""

    def __init__(self) -> None:
        from vehiclesim.output import recording as r
        self.r = r

    def alignment(self, est: AlignerEstimate, err: np.ndarray | None,
                  true: _TrueValues | None, dk_true: float | None) -> dict[str, float]:
        r = self.r
        am = 1.0 / ARCMIN
        out: dict[str, float] = {}
        for i, ax in enumerate(r.AXES_ENU):
            if err is not None:
                out[r.misalignment_error(ax)] = float(err[i] * am)
            out[r.misalignment_bound(ax, "plus")] = float(3 * est.phi_sigma[i] * am)
            out[r.misalignment_bound(ax, "minus")] = float(-3 * est.phi_sigma[i] * am)
        for i, ax in enumerate(r.AXES_XYZ):
            out[r.estimate(r.INSTALLATION, ax)] = float(est.alpha[i] * am)
            out[r.estimate(r.GYRO_DRIFT, ax)] = float(est.eps[i] * RADPS_TO_DEGPH)
            out[r.estimate(r.ACCEL_BIAS, ax)] = float(est.nabla[i] * MPS2_TO_UG)
            if true is not None:
                out[r.truth(r.INSTALLATION, ax)] = float(true.alpha[i] * am)
                out[r.truth(r.GYRO_DRIFT, ax)] = float(true.eps[i] * RADPS_TO_DEGPH)
                out[r.truth(r.ACCEL_BIAS, ax)] = float(true.nabla[i] * MPS2_TO_UG)
        out[r.estimate(r.RADAR_SCALE)] = float(est.dK * 1e6)
        if dk_true is not None:
            out[r.truth(r.RADAR_SCALE)] = float(dk_true * 1e6)
        out[f"{r.REJECTED}/total"] = float(sum(est.rejected.values()))
        return out


class AlignmentSession:
    """The aligner plus its scoring and outputs; fed by the live loop or by a log replay.

    ``feed(msg)`` passes one sensor message on (only the configured aiding speed reaches
    the filter); ``score(t, C_b_n_true, dk_true)`` after an IMU step writes an
    ``alignment.csv`` row at the filter's update rate and the recording's curves.
    """

    def __init__(
        self,
        config: AlignerConfig,
        initial_nav: NavState,
        out: Path,
        recorder: Any,
        true_vals: _TrueValues | None,
        imu_rate_hz: float,
        progress: ProgressFn | None,
        duration_s: float,
    ) -> None:
        self.aligner = Aligner(config, initial_nav)
        self.config = config
        self.table = CsvStreamWriter(out / "alignment.csv", ALIGNMENT_COLUMNS)
        self.recorder = recorder
        self.scalars = _Scalars() if recorder is not None else None
        self.true_vals = true_vals
        self.progress = progress
        self.duration_s = duration_s
        self.imu_per_output = max(1, round(imu_rate_hz / config.update_rate_hz))
        self.imu_rate_hz = float(imu_rate_hz)
        self.imu_per_raw = max(1, round(imu_rate_hz / 25.0))
        self.n_imu = 0
        self.imu_now = False
        self.err: np.ndarray | None = None
        self.dk_true: float | None = None
        self.history: tuple[list[float], list[np.ndarray], list[np.ndarray]] = ([], [], [])
        self._n_events = 0
        self._n_rejections = 0
        self.wall0 = time.perf_counter()

    def feed(self, msg: ImuSample | SpeedSample | BaroSample) -> None:
        a = self.aligner
        if isinstance(msg, ImuSample):
            a.on_imu(msg)
            self.imu_now = True
            self.n_imu += 1
            if self.recorder is not None and self.n_imu % self.imu_per_raw == 0:
                self._record_imu(msg)
        elif isinstance(msg, SpeedSample):
            if msg.source == self.config.aiding:
                a.on_speed(msg)
            if self.recorder is not None:
                self.recorder.log_scalars(msg.t, {f"{_rec().SPEED}/{msg.source}": msg.speed})
        elif isinstance(msg, BaroSample):
            a.on_baro(msg)
            if self.recorder is not None:
                self.recorder.log_scalars(msg.t, {f"{_rec().HEIGHT}/baro": msg.height})

    def _record_imu(self, msg: ImuSample) -> None:
        """Raw IMU signals at ~25 Hz: increments over the interval / its length."""
        r = _rec()
        dt = 1.0 / self.imu_rate_hz
        rate = np.degrees(np.asarray(msg.dtheta_b)) / dt
        force = np.asarray(msg.dv_b) / dt
        values = {f"{r.IMU_RATE}/{ax}": float(rate[i]) for i, ax in enumerate(r.AXES_XYZ)}
        values.update({f"{r.IMU_FORCE}/{ax}": float(force[i]) for i, ax in enumerate(r.AXES_XYZ)})
        self.recorder.log_scalars(msg.t, values)

    def score(
        self,
        t: float,
        C_b_n_true: np.ndarray | None,
        dk_true: float | None,
        truth_xyz: np.ndarray | None = None,
        origin: tuple[float, float, float] | None = None,
    ) -> None:
        """Called after the messages of time t; acts on IMU steps at the output rate."""
        if not self.imu_now:
            return
        self.imu_now = False
        if self.n_imu % self.imu_per_output:
            return
        a = self.aligner
        est = a.estimate()
        err = None if C_b_n_true is None else misalignment_rad(C_b_n_true, a.nav.C_b_n)
        self.err, self.dk_true = err, dk_true
        self.table.write_row(alignment_row(est, err, self.true_vals, dk_true, a.P[:3, :3]))
        if err is not None:
            self.history[0].append(t)
            self.history[1].append(err)
            self.history[2].append(est.phi_sigma)
        rec = self.recorder
        if rec is not None and self.scalars is not None:
            rec.log_scalars(t, self.scalars.alignment(est, err, self.true_vals, dk_true))
            if origin is not None:
                if truth_xyz is not None:
                    rec.log_path_point(t, "truth", truth_xyz)
                nav, dr = a.nav, a.dr
                rec.log_path_point(t, "sins", local_xy(nav.lat, nav.lon, nav.h, origin))
                rec.log_path_point(t, "dr", local_xy(dr.lat, dr.lon, dr.h, origin))
            self._log_filter_events()
        if self.progress is not None:
            self.progress(t, self.duration_s, time.perf_counter() - self.wall0,
                          None if err is None else err / ARCMIN)

    def _log_filter_events(self) -> None:
        a, rec = self.aligner, self.recorder
        while self._n_events < len(a.events):
            te, text = a.events[self._n_events]
            rec.log_event(te, f"sensor fault: {text}", "WARN")
            self._n_events += 1
        while self._n_rejections < len(a.rejections):
            tr, name, nis = a.rejections[self._n_rejections]
            rec.log_event(tr, f"rejected {name} update (NIS {nis:.1f})", "WARN")
            self._n_rejections += 1

    def close(self) -> None:
        self.table.close()

    def summary(self, scenario_name: str, seed: int | None, t: float,
                flags_from: AlignerConfig, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        a = self.aligner
        est = a.estimate()
        tv = self.true_vals
        ht, he, hs = self.history
        hist = (np.array(ht), np.array(he), np.array(hs)) if ht else None
        c = flags_from
        return build_summary(
            scenario=scenario_name,
            seed=seed,
            sim_time_s=t,
            wall_time_s=time.perf_counter() - self.wall0,
            misalignment_error_rad=self.err,
            misalignment_sigma_rad=est.phi_sigma,
            installation_estimate_rad=est.alpha,
            installation_sigma_rad=est.alpha_sigma,
            installation_truth_rad=None if tv is None else tv.alpha,
            rejected_updates=est.rejected,
            aiding=c.aiding,
            flags={
                "nhc": c.use_nhc,
                "attitude_difference": c.use_attitude_difference,
                "velocity_difference": c.use_velocity_difference,
                "baro": c.use_baro,
            },
            sensor_faults=sum(a.faults.values()),
            radar_scale_factor=(est.dK, est.dK_sigma, self.dk_true),
            gyro_drift_radps=(est.eps, est.eps_sigma, None if tv is None else tv.eps),
            accel_bias_mps2=(est.nabla, est.nabla_sigma, None if tv is None else tv.nabla),
            error_history=hist,
            extra={"sensor_fault_kinds": dict(a.faults), **(extra or {})},
        )


def _rec() -> Any:
    from vehiclesim.output import recording
    return recording


def nav_to_dict(nav: NavState) -> dict[str, Any]:
    return {"t": nav.t, "C_b_n": np.asarray(nav.C_b_n).tolist(), "v_n": list(map(float, nav.v_n)),
            "lat": nav.lat, "lon": nav.lon, "h": nav.h}


def nav_from_dict(d: dict[str, Any]) -> NavState:
    return NavState(float(d["t"]), np.array(d["C_b_n"], dtype=float),
                    np.array(d["v_n"], dtype=float), float(d["lat"]), float(d["lon"]),
                    float(d["h"]))


def run_scenario(
    scenario: Scenario,
    seed: int | None = None,
    out_dir: str | Path = "out/run",
    *,
    record: bool = True,
    progress: ProgressFn | None = None,
    chassis_source: Iterable[ChassisState] | None = None,
    truth_replay: str | Path | None = None,
    save_physics_truth: bool = True,
) -> dict[str, Any]:
    """Run one scenario and return its summary (also written to ``summary.json``).

    The truth comes from PyBullet (default), from ``chassis_source`` (an iterable of
    chassis states, e.g. the analytic sources of :mod:`vehiclesim.truth.analytic`, starting
    at t = 0 and stepping at the physics rate), or from ``truth_replay``: the
    ``truth_physics.npz`` of an earlier run of the same scenario, replayed through fresh
    sensors (this seed) and the aligner without PyBullet -- how Monte Carlo campaigns
    vary the sensor noise over one physical drive.
    """
    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ss_physics, ss_sensors, ss_align = np.random.SeedSequence(seed).spawn(3)

    s = scenario.sensors
    o = scenario.origin
    origin = (math.radians(o.lat_deg), math.radians(o.lon_deg), o.h_m)
    sim = None
    truth_log = None
    if truth_replay is not None:
        rows = _replayed_rows(truth_replay, origin)
    else:
        if chassis_source is None:
            states, sim = _physics_source(scenario, ss_physics)
        else:
            states = iter(chassis_source)
        truth_log = TruthLog() if save_physics_truth else None
        rows = _built_rows(states, TruthBuilder(scenario, truth_log))
    suite = SensorSuite(scenario, ss_sensors)
    true_vals = _TrueValues.from_errors(suite.true_errors)
    config = aligner_config(scenario)
    recorder = _open_recorder(out, scenario) if record else None
    tiles = (_TerrainTiles(sim, scenario.route_length_m)
             if recorder is not None and sim is not None else None)
    s_travelled = 0.0
    logs: LogWriter | None = None
    session: AlignmentSession | None = None
    static = scenario.alignment.coarse == "static"
    coarse_imu: list[ImuSample] = []
    nav0: NavState | None = None
    was_airborne = False
    slipping = False
    pose_every = max(1, scenario.physics.rate_hz // 25)
    t = 0.0
    try:
        for k, (row, p_w, C_m_w) in enumerate(rows):
            t = row.t
            if logs is None:
                if not static:
                    nav0 = coarse_given(scenario, row, np.random.default_rng(ss_align))
                meta = make_metadata(
                    scenario.name, s.imu.rate_hz, s.imu.lever_arm_m, s.radar.rate_hz,
                    s.radar.lever_arm_m, s.odometer.rate_hz, s.baro.rate_hz,
                    o.lat_deg, o.lon_deg, o.h_m, seed=seed, ideal_sensors=suite.ideal,
                    aligner_config=asdict(config), coarse_s=scenario.alignment.coarse_duration_s,
                    **({} if nav0 is None else {"initial_nav": nav_to_dict(nav0)}),
                )
                logs = LogWriter(out, meta)
            messages = suite.step(None, row)
            imu_step = False
            for msg in messages:
                logs.write(msg)
                imu_step |= isinstance(msg, ImuSample)
            if imu_step:
                logs.write_truth(sensor_log_truth_values(row))
            if session is None:
                if nav0 is None:  # static coarse alignment: collect until the period ends
                    coarse_imu.extend(m for m in messages if isinstance(m, ImuSample))
                    if t < scenario.alignment.coarse_duration_s - 1e-9:
                        continue
                    nav0 = coarse_static(coarse_imu, meta["origin"])
                    messages = []  # consumed by the coarse alignment
                # the coarse alignment hands over to the fine alignment
                session = AlignmentSession(config, nav0, out, recorder, true_vals,
                                           s.imu.rate_hz, progress, scenario.duration_s)
            for msg in messages:
                session.feed(msg)
            session.score(t, row.C_b_n, suite.true_errors.radar.dK,
                          local_xy(row.imu_lat, row.imu_lon, row.imu_h, origin), origin)
            if recorder is not None:
                if k % pose_every == 0:
                    s_travelled += float(np.linalg.norm(row.v_n[:2])) * pose_every * (
                        1.0 / scenario.physics.rate_hz)
                    if tiles is not None:
                        tiles.update(recorder, s_travelled)
                    recorder.log_pose(t, p_w, quat_from_rotation_matrix(C_m_w))
                    _record_truth_signals(recorder, t, row)
                # physics events: take-off / landing and slide start / end
                if row.airborne != was_airborne:
                    recorder.log_event(t, "jump: all wheels off the ground" if row.airborne
                                       else "landing", "WARN" if row.airborne else "INFO")
                    was_airborne = row.airborne
                slide = abs(row.side_slip_deg) > 2.0 and float(np.hypot(*row.v_n[:2])) > 2.0
                if slide != slipping:
                    recorder.log_event(t, f"side slip {row.side_slip_deg:+.1f} deg" if slide
                                       else "side slip over", "WARN" if slide else "INFO")
                    slipping = slide
            if t >= scenario.duration_s - 1e-9:
                break
    finally:
        if logs is not None:
            logs.close()
        if session is not None:
            session.close()
        if recorder is not None:
            recorder.close()
        if sim is not None:
            sim.close()
    if session is None:
        raise RuntimeError("the chassis source produced no state")
    if truth_log is not None:
        np.savez_compressed(out / "truth_physics.npz", **truth_log.as_dict())
    source = "live" if truth_replay is None else f"truth replay {truth_replay}"
    summary = session.summary(scenario.name, seed, t, config,
                              {"ideal_sensors": suite.ideal, "source": source})
    write_json_atomic(out / "summary.json", summary)
    return summary


def _open_recorder(out: Path, scenario: Scenario) -> Any:
    from vehiclesim.output.recording import Recorder

    rec = Recorder(out / "recording.rrd", "vehiclesim", recording_name=scenario.name)
    # a full-size car body over the m origin (rear axle centre), RFU
    rec.log_car_box(np.array([0.9, 2.25, 0.55]), np.array([0.0, 1.35, 0.45]))
    return rec


class _TerrainTiles:
    """Terrain mesh tiles along the route, logged (static) as the car approaches them, so
    a short run of a long route draws only what it reaches and the cost is spread."""

    def __init__(self, sim: Any, length_m: float, tile_m: float = 160.0,
                 resolution_m: float = 4.0, ahead_m: float = 300.0) -> None:
        self.sim, self.tile_m, self.resolution_m, self.ahead_m = sim, tile_m, resolution_m, ahead_m
        self.s_centres = np.arange(0.0, length_m + tile_m, 0.8 * tile_m)
        self.next = 0

    def update(self, rec: Any, s_travelled: float) -> None:
        while self.next < len(self.s_centres) and \
                self.s_centres[self.next] - 0.5 * self.tile_m < s_travelled + self.ahead_m:
            c = np.asarray(self.sim.route.point(float(self.s_centres[self.next])))
            vertices, faces, colors = self.sim.terrain.mesh(c, self.tile_m, self.resolution_m)
            rec.log_static_terrain(vertices, faces, colors, tile=self.next)
            self.next += 1


def _record_truth_signals(recorder: Any, t: float, row: TruthRow) -> None:
    from vehiclesim.output import recording as r
    values = {f"{r.WHEEL_SLIP}/{w}": float(row.wheels.slip_ratio[i])
              for i, w in enumerate(WHEEL_NAMES)}
    values[f"{r.SIDE_SLIP}/angle"] = row.side_slip_deg
    C = row.C_m_n
    values[f"{r.SPEED}/truth"] = float(C[:, 1] @ row.v_n)
    recorder.log_scalars(t, values)


# --- replay on a recorded log -------------------------------------------------------


def align_log(
    logdir: str | Path,
    out_dir: str | Path,
    *,
    overrides: dict[str, object] | None = None,
    record: bool = True,
    progress: ProgressFn | None = None,
) -> dict[str, Any]:
    """Run the aligner on a recorded sensor log (the :mod:`align.logs` format).

    The filter model comes from the log's ``aligner_config`` (written by a live run) or,
    for a user's own log, from the defaults (the paper's sensor grades) with the lever
    arms of ``log.json``; ``overrides`` (``{"alignment.use_nhc": False, ...}``, as from the
    command line) switch measurement sets and the aiding. The initial attitude is the
    log's ``initial_nav`` or, without it, a static coarse alignment over the first
    ``coarse_s`` seconds (the car must stand still then). ``truth.csv``, when present,
    scores the result; without it the errors are null.
    """
    messages, meta, truth = read_sensor_log(logdir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = _config_from_log(meta, overrides or {})
    imu = [m for m in messages if isinstance(m, ImuSample)]
    if not imu:
        raise ValueError(f"{logdir}: no IMU samples")
    origin_d = meta.get("origin") or {}
    if "initial_nav" in meta:
        nav0 = nav_from_dict(meta["initial_nav"])
    else:
        if not origin_d:
            raise ValueError(f"{logdir}/log.json: needs 'initial_nav' or 'origin' (lat_deg, "
                             "lon_deg, h_m) to start the navigation")
        coarse_s = float(meta.get("coarse_s", 30.0))
        nav0 = coarse_static([m for m in imu if m.t <= coarse_s + 1e-9], origin_d)
        messages = [m for m in messages if m.t > nav0.t]
    origin = (nav0.lat, nav0.lon, nav0.h)
    if origin_d:
        origin = (math.radians(origin_d["lat_deg"]), math.radians(origin_d["lon_deg"]),
                  float(origin_d["h_m"]))
    recorder = None
    if record:
        from vehiclesim.output.recording import Recorder

        recorder = Recorder(out / "recording.rrd", "vehiclesim",
                            recording_name=f"{meta.get('scenario', 'log')} (replay)")
    truth_by_t = _truth_lookup(truth)
    duration = messages[-1].t if messages else 0.0
    session = AlignmentSession(config, nav0, out, recorder, None, meta["sensors"]["imu"]["rate_hz"],
                               progress, duration)
    for issue in meta.get("issues", []):
        session.aligner.events.append((0.0, f"log: {issue}"))
    t = nav0.t
    try:
        for msg in messages:
            t = msg.t
            session.feed(msg)
            if session.imu_now:
                C_true, xyz = truth_by_t(msg.t, origin)
                session.score(msg.t, C_true, None, xyz, origin)
    finally:
        session.close()
        if recorder is not None:
            recorder.close()
    summary = session.summary(str(meta.get("scenario", "log")), meta.get("seed"), t, config,
                              {"source": f"log {Path(logdir)}",
                               "log_issues": [str(x) for x in meta.get("issues", [])][:100]})
    write_json_atomic(out / "summary.json", summary)
    return summary


def _config_from_log(meta: dict[str, Any], overrides: dict[str, object]) -> AlignerConfig:
    names = {f.name for f in fields(AlignerConfig)}
    given = {k: (tuple(v) if isinstance(v, list) else v)
             for k, v in (meta.get("aligner_config") or {}).items() if k in names}
    sensors = meta.get("sensors", {})
    given.setdefault("r_imu_m", tuple(sensors.get("imu", {}).get("lever_arm_m", (0, 0, 0))))
    given.setdefault("r_sensor_m",
                     tuple(sensors.get("radar", {}).get("lever_arm_m", (0, 0, 0))))
    for key, value in overrides.items():
        field = key.removeprefix("alignment.")
        if field not in names:
            raise ValueError(f"override {key!r}: not an aligner setting")
        given[field] = value
    if overrides.get("alignment.aiding") == "odometer":
        given["r_sensor_m"] = (0.0, 0.0, 0.0)  # the odometer measures at the rear axle
    return AlignerConfig(**given)


def _truth_lookup(truth: dict[str, np.ndarray] | None) -> Callable[
    [float, tuple[float, float, float]], tuple[np.ndarray | None, np.ndarray | None]
]:
    """t -> (C_b_n, world xyz) from ``truth.csv`` rows at the IMU times (exact time match)."""
    if truth is None or len(truth.get("t", [])) == 0:
        return lambda t, origin: (None, None)
    ts = truth["t"]
    q = np.stack([truth["q_w"], truth["q_x"], truth["q_y"], truth["q_z"]], axis=1)

    def lookup(t: float, origin: tuple[float, float, float]) -> tuple[
        np.ndarray | None, np.ndarray | None
    ]:
        i = int(np.searchsorted(ts, t))
        if i >= len(ts) or abs(ts[i] - t) > 1e-6:
            return None, None
        from align.rotations import rotation_matrix_from_quat

        xyz = local_xy(float(truth["lat"][i]), float(truth["lon"][i]), float(truth["h"][i]),
                       origin)
        return rotation_matrix_from_quat(q[i]), xyz

    return lookup
