"""What of a run goes into its Rerun recording, and when: the pipeline's recording sink.

:class:`RecordingSink` takes the run's frames and estimates and writes them through a
:class:`~vehiclesim.output.recording.Recorder`: the car's pose and paths (truth, SINS,
DR) at :data:`POSE_RATE_HZ`, the terrain in tiles as the car reaches them, the raw IMU
signals at :data:`RAW_IMU_RATE_HZ`, every estimate with its 3-sigma bounds and truth
(:func:`alignment_scalars`), test ratios, events (faults, rejected updates, slides), and
at the end the Result tab's text (:func:`result_markdown`) and the finished layout. No
rerun import here: the recorder holds it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from align.messages import ImuSample, SpeedSample
from align.rotations import quat_from_rotation_matrix
from align.units import ARCMIN, MPS2_TO_UG, RADPS_TO_DEGPH
from vehiclesim.output.blueprint import (
    PATH_LEGEND,
    SETTLED_PLOTS,
    RunView,
    default_blueprint,
    state_verdict,
)
from vehiclesim.output.paths import (
    ACCEL_BIAS,
    AXES_ENU,
    AXES_XYZ,
    GYRO_DRIFT,
    HEIGHT,
    IMU_FORCE,
    IMU_RATE,
    INSTALLATION,
    REJECTED,
    RESULT,
    SCALE_FACTOR,
    SIDE_SLIP,
    SPEED,
    TEST_RATIO,
    TEST_RATIO_LIMITS,
    VIBRATION_CONING,
    VIBRATION_HF_ANGLE,
    VIBRATION_HF_VELOCITY,
    WHEEL_SLIP,
    WHEELS,
    estimate_bound,
    misalignment_bound,
    misalignment_error,
    ratio_series,
)
from vehiclesim.output.paths import estimate as estimate_path
from vehiclesim.output.paths import truth as truth_path
from vehiclesim.output.plot_ranges import SettledRanges
from vehiclesim.output.recording import Recorder
from vehiclesim.truth.geodesy import local_xy

RAW_IMU_RATE_HZ = 25.0  # raw IMU signals in the Signals tab: enough to see bounce and turns
POSE_RATE_HZ = 25  # car pose and truth signals
SLIDE_SIDE_SLIP_DEG = 2.0  # an event when the side slip exceeds this ...
SLIDE_MIN_SPEED_MPS = 2.0  # ... at more than this speed


class _TerrainTiles:
    """Terrain mesh tiles along the route, logged (static) as the car approaches them, so
    a short run of a long route draws only what it reaches and the cost is spread."""

    def __init__(
        self,
        scenery: Any,
        length_m: float,
        tile_m: float = 160.0,
        resolution_m: float = 4.0,
        ahead_m: float = 300.0,
    ) -> None:
        self.scenery, self.tile_m, self.resolution_m = scenery, tile_m, resolution_m
        self.ahead_m = ahead_m
        self.s_centres = np.arange(0.0, length_m + tile_m, 0.8 * tile_m)
        self.next = 0

    def update(self, rec: Recorder, s_travelled: float) -> None:
        while (
            self.next < len(self.s_centres)
            and self.s_centres[self.next] - 0.5 * self.tile_m < s_travelled + self.ahead_m
        ):
            c = np.asarray(self.scenery.route.point(float(self.s_centres[self.next])))
            vertices, faces, colors = self.scenery.terrain.mesh(c, self.tile_m, self.resolution_m)
            rec.log_static_terrain(vertices, faces, colors, tile=self.next)
            self.next += 1


# Entity names of every estimate's plot values, built once (an estimate logs about 60).
_MISALIGNMENT_KEYS = tuple(
    (misalignment_error(ax), misalignment_bound(ax, "plus"), misalignment_bound(ax, "minus"))
    for ax in AXES_ENU
)
_STATE_GROUPS = (INSTALLATION, GYRO_DRIFT, ACCEL_BIAS)
_STATE_KEYS = {
    group: tuple(
        (
            estimate_path(group, ax),
            estimate_bound(group, ax, "plus"),
            estimate_bound(group, ax, "minus"),
            truth_path(group, ax),
        )
        for ax in AXES_XYZ
    )
    for group in _STATE_GROUPS
}
_SCALE_FACTOR_KEYS = (
    estimate_path(SCALE_FACTOR),
    estimate_bound(SCALE_FACTOR, None, "plus"),
    estimate_bound(SCALE_FACTOR, None, "minus"),
    truth_path(SCALE_FACTOR),
)
_VIBRATION_KEYS = tuple(
    f"{v}/metric" for v in (VIBRATION_CONING, VIBRATION_HF_ANGLE, VIBRATION_HF_VELOCITY)
)
_VIBRATION_SCALES = (1e12, 1e6, 1e3)  # to the legends' units (see paths.py)
_LIMIT_KEYS = {f"{TEST_RATIO}/{key}": value for key, value in TEST_RATIO_LIMITS.items()}
_IMU_KEYS = tuple(f"{IMU_RATE}/{ax}" for ax in AXES_XYZ) + tuple(
    f"{IMU_FORCE}/{ax}" for ax in AXES_XYZ
)
_BARO_KEY = f"{HEIGHT}/baro"
_POSE_KEYS = tuple(f"{WHEEL_SLIP}/{w}" for w in WHEELS) + (
    f"{SIDE_SLIP}/angle",
    f"{SPEED}/truth",
)


def alignment_scalars(
    estimate: Any, true: Any, installation_true: np.ndarray | None = None
) -> dict[str, float]:
    """Plot values of one estimate (entity -> value, in the legend's unit); ``true`` the
    run's :class:`~vehiclesim.output.table.TrueSensorValues` or None;
    ``installation_true`` (rad, x y z) the installation the verdict scores against (the
    physical one), else ``true``'s configured one."""
    est, err = estimate.filter, estimate.error
    am = 1.0 / ARCMIN
    out: dict[str, float] = {}
    phi_sigma = est.phi_sigma.tolist()
    errors = None if err is None else np.asarray(err).tolist()
    for i, (k_err, k_plus, k_minus) in enumerate(_MISALIGNMENT_KEYS):
        if errors is not None:
            out[k_err] = errors[i] * am
        out[k_plus] = 3 * phi_sigma[i] * am
        out[k_minus] = -3 * phi_sigma[i] * am
    for group, values, sigmas, scale in (
        (INSTALLATION, est.alpha, est.alpha_sigma, am),
        (GYRO_DRIFT, est.eps, est.eps_sigma, RADPS_TO_DEGPH),
        (ACCEL_BIAS, est.nabla, est.nabla_sigma, MPS2_TO_UG),
    ):
        v, s = values.tolist(), sigmas.tolist()
        for i, (k_est, k_plus, k_minus, _) in enumerate(_STATE_KEYS[group]):
            value, band = v[i] * scale, 3.0 * (s[i] * scale)
            out[k_est] = value
            out[k_plus] = value + band
            out[k_minus] = value - band
    if true is not None:
        alpha = true.alpha if installation_true is None else installation_true
        for group, truth_values, scale in (
            (INSTALLATION, alpha, am),
            (GYRO_DRIFT, true.eps, RADPS_TO_DEGPH),
            (ACCEL_BIAS, true.nabla, MPS2_TO_UG),
        ):
            tv = np.asarray(truth_values, dtype=float).tolist()
            for i, keys in enumerate(_STATE_KEYS[group]):
                out[keys[3]] = tv[i] * scale
    k_est, k_plus, k_minus, k_truth = _SCALE_FACTOR_KEYS
    value, band = float(est.dK) * 1e6, 3.0 * (float(est.dK_sigma) * 1e6)
    out[k_est], out[k_plus], out[k_minus] = value, value + band, value - band
    if estimate.dk_true is not None:
        out[k_truth] = float(estimate.dk_true * 1e6)
    out[f"{REJECTED}/total"] = float(sum(est.rejected.values()))
    health = getattr(estimate, "health", None)
    if health is not None:
        for name, r in health.test_ratio.items():
            out[ratio_series(name)] = float(r)  # NaN (no update since the last): a gap
        out.update(_LIMIT_KEYS)
        metrics = zip(_VIBRATION_KEYS, health.vibration, _VIBRATION_SCALES, strict=True)
        for key, metric, scale in metrics:
            out[key] = float(metric) * scale
    return out


def sliding(side_slip_deg: Any, v_e: Any, v_n: Any) -> Any:
    """Whether the car slides (a recording's slide event): its side slip (deg) over
    :data:`SLIDE_SIDE_SLIP_DEG` while it moves faster than :data:`SLIDE_MIN_SPEED_MPS`
    over the ground (``v_e``, ``v_n`` m/s); floats or arrays of the steps."""
    return (np.abs(side_slip_deg) > SLIDE_SIDE_SLIP_DEG) & (
        np.hypot(v_e, v_n) > SLIDE_MIN_SPEED_MPS
    )


class RecordingSink:
    """Streams a run into ``recording.rrd``: car pose, terrain, paths, sensor signals,
    estimates against truth and their 3-sigma bounds, events (see
    :class:`vehiclesim.pipeline.frames.Sink`)."""

    needs_frames = True

    def __init__(
        self,
        path: Path,
        name: str,
        origin: tuple[float, float, float],
        imu_rate_hz: float,
        physics_rate_hz: float | None,
        true_values: Any,
        scenery: Any = None,
        route_length_m: float = 0.0,
        notes: tuple[str, ...] = (),
        states: Any = None,
        aiding: str | None = None,
    ) -> None:
        self.rec = Recorder(path, "vehiclesim", recording_name=name)
        self._name = name
        self._aiding = aiding or getattr(states, "scale_factor_name", None)
        self.rec.log_document(
            RESULT, f"# {name}\n\nThe run is going: the result appears here at its end."
        )
        self._car_w: np.ndarray | None = None
        self._lo = [math.inf] * 3  # the paths' bounding box in w, m
        self._hi = [-math.inf] * 3
        self._n_events = 0
        self._ranges = SettledRanges(SETTLED_PLOTS)
        # a full-size car body over the m origin (rear axle centre), RFU
        self.rec.log_car_box(np.array([0.9, 2.25, 0.55]), np.array([0.0, 1.35, 0.45]))
        self._origin = origin
        self._true = true_values
        self._states = states  # a StateConsistency: an event when a state leaves 3 sigma
        self._imu_dt = 1.0 / imu_rate_hz
        self._imu_per_raw = max(1, round(imu_rate_hz / RAW_IMU_RATE_HZ))
        self._n_imu = 0
        self._pose_every = max(1, round((physics_rate_hz or POSE_RATE_HZ) / POSE_RATE_HZ))
        self._pose_dt = 1.0 / (physics_rate_hz or POSE_RATE_HZ)
        self._n_frames = 0
        self._tiles = None if scenery is None else _TerrainTiles(scenery, route_length_m)
        self._s_travelled = 0.0
        self._airborne = False
        self._sliding = False
        for note in notes:
            self._event(0.0, note, "WARN")

    def on_frame(self, frame: Any) -> None:
        for msg in frame.messages:
            self._log_message(msg)
        truth = frame.truth
        if truth is not None and truth.row is not None:
            self._log_truth(frame.t, truth)

    def _log_truth(self, t: float, truth: Any) -> None:
        """The car's pose at its rate and the physics events of a frame's truth with its
        physics row (a log's truth has none)."""
        row = truth.row
        if self._n_frames % self._pose_every == 0:
            self._log_pose(row, truth.car_w, truth.C_m_w)
        self._n_frames += 1
        slide = bool(sliding(row.side_slip_deg, row.v_n[0], row.v_n[1]))
        self._log_physics_events(t, row.airborne, slide, row.side_slip_deg)

    def _log_steps(self, steps: Any) -> None:
        """:meth:`_log_truth` of every step of a block's
        :class:`~vehiclesim.pipeline.frames.StepTruths`: the steps that draw a pose or
        start or end a jump or a slide found on the columns, each logged in step order."""
        n = len(steps)
        k = np.arange(n)
        poses = (self._n_frames + k) % self._pose_every == 0
        self._n_frames += n
        airborne = steps.airborne
        slide = sliding(steps.side_slip_deg, steps.v_n[:, 0], steps.v_n[:, 1])
        changes = (airborne != np.r_[self._airborne, airborne[:-1]]) | (
            slide != np.r_[self._sliding, slide[:-1]]
        )
        for i in np.flatnonzero(poses | changes).tolist():
            if poses[i]:
                self._log_pose(*steps.pose(i))
            if changes[i]:
                self._log_physics_events(
                    float(steps.t[i]),
                    bool(airborne[i]),
                    bool(slide[i]),
                    float(steps.side_slip_deg[i]),
                )

    def on_block(self, block: Any) -> None:
        """:meth:`on_frame` for each frame of a
        :class:`~vehiclesim.pipeline.frames.FrameBlock`: the IMU's raw signals of the
        samples it would log, taken from the block's columns, the aiding messages one by
        one, and the truth of each frame where the block's truths carry physics rows."""
        imu = np.flatnonzero(block.has_imu)
        first = (-self._n_imu - 1) % self._imu_per_raw  # the sample that counts to a log
        picks = imu[first :: self._imu_per_raw]
        rates = (np.degrees(block.dtheta_b[picks]) / self._imu_dt).tolist()
        forces = (block.dv_b[picks] / self._imu_dt).tolist()
        for t, rate, force in zip(block.t[picks].tolist(), rates, forces, strict=True):
            self.rec.log_scalar_row(t, _IMU_KEYS, rate + force)
        self._n_imu += len(imu)
        for messages in block.others:
            for msg in messages:
                self._log_message(msg)
        if block.steps is not None:  # every physics step, not only the frames'
            self._log_steps(block.steps)
        elif block.truth_rows:
            for j in range(len(block)):
                truth = block.truth_at(j)
                if truth is not None and truth.row is not None:
                    self._log_truth(float(block.t[j]), truth)

    def _log_message(self, msg: Any) -> None:
        if isinstance(msg, ImuSample):  # raw signals, increments / interval
            self._n_imu += 1
            if self._n_imu % self._imu_per_raw == 0:
                rate = (np.degrees(msg.dtheta_b) / self._imu_dt).tolist()
                force = (np.asarray(msg.dv_b) / self._imu_dt).tolist()
                self.rec.log_scalar_row(msg.t, _IMU_KEYS, rate + force)
        elif isinstance(msg, SpeedSample):
            name = msg.source if msg.valid else f"{msg.source}_no_return"
            self.rec.log_scalar(msg.t, f"{SPEED}/{name}", msg.speed)
        else:
            self.rec.log_scalar(msg.t, _BARO_KEY, msg.height)

    def _log_pose(self, row: Any, car_w: np.ndarray, C_m_w: np.ndarray) -> None:
        ve, vn, _ = row.v_n.tolist()
        self._s_travelled += math.hypot(ve, vn) * self._pose_every * self._pose_dt
        if self._tiles is not None:
            self._tiles.update(self.rec, self._s_travelled)
        self._car_w = np.asarray(car_w, dtype=np.float64)
        self.rec.log_pose(row.t, car_w, quat_from_rotation_matrix(C_m_w))
        values = row.wheels.slip_ratio.tolist()
        values.append(row.side_slip_deg)
        values.append(float(row.C_m_n[:, 1] @ row.v_n))
        self.rec.log_scalar_row(row.t, _POSE_KEYS, values)

    def _log_physics_events(
        self, t: float, airborne: bool, slide: bool, side_slip_deg: float
    ) -> None:
        """Take-off and landing; a slide's start and end (``slide``: the side slip over
        its threshold while moving)."""
        if airborne != self._airborne:
            self._event(
                t,
                "jump: all wheels off the ground" if airborne else "landing",
                "WARN" if airborne else "INFO",
            )
            self._airborne = airborne
        if slide != self._sliding:
            self._event(
                t,
                f"side slip {side_slip_deg:+.1f} deg" if slide else "side slip over",
                "WARN" if slide else "INFO",
            )
            self._sliding = slide

    def _event(self, t: float, text: str, level: str) -> None:
        self.rec.log_event(t, text, level)
        self._n_events += 1

    def _path_point(self, t: float, name: str, p_w: np.ndarray) -> None:
        p = np.asarray(p_w, dtype=np.float64).tolist()
        if math.isfinite(p[0] + p[1] + p[2]):
            self._lo = [min(a, b) for a, b in zip(self._lo, p, strict=True)]
            self._hi = [max(a, b) for a, b in zip(self._hi, p, strict=True)]
        self.rec.log_path_point(t, name, p)

    def on_estimate(self, estimate: Any) -> None:
        t = estimate.t
        events = list(estimate.events)
        if self._states is not None:
            events += self._states.add(estimate)
        # the truth line is what the verdict scores: the physical installation
        alpha = None if self._states is None else self._states.installation_truth()
        scalars = alignment_scalars(estimate, self._true, alpha)
        self.rec.log_scalars(t, scalars)
        self._ranges.add(t, scalars)
        if estimate.truth is not None:
            self._path_point(t, "truth", estimate.truth.imu_w)
        self._path_point(t, "sins", local_xy(*estimate.sins_llh, self._origin))
        self._path_point(t, "dr", local_xy(*estimate.dr_llh, self._origin))
        for te, text, level in events:
            self._event(te, text, level)

    def close(self, result: Any) -> None:
        """Write the result document and the finished run's layout, then the file."""
        try:
            states = self._states.report() if self._states is not None else None
            self.rec.log_document(RESULT, result_markdown(self._name, result, states, self._true))
            bounded = all(math.isfinite(x) for x in self._lo)
            self.rec.send_blueprint(
                default_blueprint(
                    RunView(
                        car_w=None if self._car_w is None else tuple(self._car_w.tolist()),
                        route_min_w=tuple(self._lo) if bounded else None,
                        route_max_w=tuple(self._hi) if bounded else None,
                        n_events=self._n_events,
                        states=states,
                        aiding=self._aiding,
                        plot_ranges=self._ranges.ranges(),
                    )
                )
            )
        finally:
            self.rec.close()


def _cell(x: float | None, digits: int = 3) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def result_markdown(
    name: str,
    result: Any,
    states: Mapping[str, Mapping[str, Any]] | None,
    true: Any = None,
) -> str:
    """The Result tab: the misalignment error against the filter's sigma and every state
    with its verdict, from a :class:`~vehiclesim.pipeline.frames.RunResult` (None: the
    run failed) and the per-state report."""
    if result is None:
        return (
            f"# {name}: no result\n\nThe run failed or was interrupted; "
            "`summary.json` says why. The plots show what was recorded."
        )
    est = result.final
    lines = [
        f"# {name}: the answer at t = {result.t_end:.1f} s",
        "",
        f"Paths in the 3D views: {PATH_LEGEND}.",
        "",
        "## Misalignment (true residual SINS attitude error)",
        "",
        "| axis | error [arcmin] | filter 1 sigma [arcmin] | verdict |",
        "|---|---:|---:|---|",
    ]
    for i, ax in enumerate(AXES_ENU):
        sigma = float(est.phi_sigma[i] / ARCMIN)
        if result.error is None:
            err, verdict = None, "no truth"
        else:
            err = float(result.error[i] / ARCMIN)
            verdict = "inside 3 sigma" if abs(err) <= 3.0 * sigma else "**OUTSIDE 3 sigma**"
        lines.append(f"| {ax} | {_cell(err)} | {_cell(sigma)} | {verdict} |")
    if states:
        lines += [
            "",
            "## Estimated states (error = estimate - truth)",
            "",
            "| state | unit | error | sigma | error / sigma | inside 3 sigma | verdict |",
            "|---|---|---:|---:|---:|---:|---|",
        ]
        for key, st in states.items():
            verdict = state_verdict(st)
            if verdict.startswith("OUTSIDE") or verdict in ("not estimated", "unobserved"):
                verdict = f"**{verdict}**"
            frac = st.get("inside_3sigma_fraction")
            lines.append(
                f"| {key.replace('_', ' ')} | {st.get('unit', '')} | {_cell(st.get('error'))} "
                f"| {_cell(st.get('sigma'))} | {_cell(st.get('error_over_sigma'), 2)} "
                f"| {'-' if frac is None else f'{100 * frac:.0f} %'} | {verdict} |"
            )
        lines += [
            "",
            "*not estimated*: the filter never updates it; *unobserved*: its sigma ended "
            "within 5 % of its prior, so the estimate says nothing about it.",
        ]
    rejected = dict(getattr(est, "rejected", {}) or {})
    total = sum(rejected.values())
    lines += [
        "",
        "Rejected updates: "
        + (", ".join(f"{k} {v}" for k, v in rejected.items() if v) if total else "none"),
    ]
    return "\n".join(lines) + "\n"
