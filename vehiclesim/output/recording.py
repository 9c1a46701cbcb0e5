"""The Rerun recording of a run: the one module of the project that imports rerun.

A :class:`Recorder` streams to an ``.rrd`` file from the first step (a file sink; nothing
is held until the end). One timeline, ``sim_time``, in simulated seconds.

Cost model (rerun-sdk 0.41, measured with scripts/bench_recording.py): one ``log`` call costs
30-95 us, so per-step data (scalars, poses) is buffered in Python lists and sent as
columns (``send_columns``) about once a second of wall time, followed by ``flush()``:
a killed run loses at most about that second. Rare data (events, terrain, paths) is
logged directly.

Inputs are plain arrays in the project's conventions (``align`` docstring): positions in
the PyBullet world w (x East, y North, z Up, metres), quaternions scalar first
``[w, x, y, z]``. Rerun wants ``[x, y, z, w]``; the conversion happens here only.

What a user sees first: the viewer opens a finished run at its end on the Result tab
(the misalignment error against the filter's sigma, every state's verdict), the 3D view
following the car with the terrain shaded by its normals, a whole-route view, and plot
names that say which estimates to trust. A run still going opens following the newest
data. The end-of-run layout is sent when the sink closes (:func:`default_blueprint`
with a :class:`RunView`); ``scripts/screenshot.py`` shows it in the real viewer.

Entity paths live in :mod:`vehiclesim.output.paths` (no rerun import) so the pipeline, the
tests and the blueprint agree.
Every scalar series is its own entity holding one value per row; its label, colour and
unit are set once by static ``SeriesLines`` (see :data:`SERIES`). A value that is not
finite (e.g. a truth that does not exist) is dropped from the column, leaving a gap.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from align.rotations import quat_from_rotation_matrix
from align.units import ARCMIN, MPS2_TO_UG, RADPS_TO_DEGPH
from vehiclesim.output.paths import (
    ACCEL_BIAS,
    AXES_ENU,
    AXES_XYZ,
    CAR,
    CAR_BODY,
    EVENTS,
    GYRO_DRIFT,
    HEIGHT,
    IMU_FORCE,
    IMU_RATE,
    INSTALLATION,
    MISALIGNMENT,
    PATHS,
    REJECTED,
    RESULT,
    SCALE_FACTOR,
    SIDE_SLIP,
    SPEED,
    TERRAIN,
    TEST_RATIO,
    TEST_RATIO_LIMITS,
    TEST_RATIO_MEASUREMENTS,
    VIBRATION_CONING,
    VIBRATION_HF_ANGLE,
    VIBRATION_HF_VELOCITY,
    WHEEL_SLIP,
    WHEELS,
    WORLD,
    estimate_bound,
    misalignment_bound,
    misalignment_error,
    ratio_series,
)
from vehiclesim.output.paths import estimate as estimate_path
from vehiclesim.output.paths import truth as truth_path
from vehiclesim.output.plot_ranges import SettledRanges
from vehiclesim.truth.geodesy import local_xy

_AXIS_RGB = {
    "x": (220, 50, 47),
    "y": (60, 160, 60),
    "z": (38, 110, 210),
    "east": (220, 50, 47),
    "north": (60, 160, 60),
    "up": (38, 110, 210),
}
_GREY = (150, 150, 150)
_TRUTH_RGB = (235, 235, 235)  # truths light on the viewer's dark background
# Paths drawn widest first underneath, so where they overlap all three still show.
_PATH_RGB = {"truth": (245, 245, 245), "sins": (240, 60, 60), "dr": (40, 190, 255)}
_PATH_WIDTH = {"truth": 4.0, "sins": 2.5, "dr": 1.2}  # UI points
_PATH_LEGEND = "truth white, SINS red, DR cyan"

# The estimated states: (group entity, axes or (None,), unit, state key prefix in summary.json).
_STATE_GROUPS = (
    (INSTALLATION, AXES_XYZ, "arcmin", "installation"),
    (GYRO_DRIFT, AXES_XYZ, "deg/h", "gyro_drift"),
    (ACCEL_BIAS, AXES_XYZ, "ug", "accel_bias"),
    (SCALE_FACTOR, (None,), "ppm", "scale_factor"),
)


# the estimate plots whose finished layout frames the settled part of the run
SETTLED_PLOTS = (MISALIGNMENT, INSTALLATION, GYRO_DRIFT, ACCEL_BIAS, SCALE_FACTOR)


def _lighter(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return tuple(int(c + 0.55 * (255 - c)) for c in rgb)  # type: ignore[return-value]


def _series_table() -> dict[str, tuple[str, tuple[int, int, int], float]]:
    """Entity path -> (legend label, RGB colour, line width in UI points)."""
    s: dict[str, tuple[str, tuple[int, int, int], float]] = {}
    for a in AXES_ENU:
        s[misalignment_error(a)] = (f"{a} error [arcmin]", _AXIS_RGB[a], 2.0)
        s[misalignment_bound(a, "plus")] = ("+3 sigma", _GREY, 1.0)
        s[misalignment_bound(a, "minus")] = ("-3 sigma", _GREY, 1.0)
    for group, axes, unit, _ in _STATE_GROUPS:
        for a in axes:
            rgb = _AXIS_RGB[a or "z"]
            s[estimate_path(group, a)] = (f"estimate [{unit}]", rgb, 2.0)
            s[truth_path(group, a)] = (f"truth [{unit}]", _TRUTH_RGB, 1.5)
            s[estimate_bound(group, a, "plus")] = ("estimate +3 sigma", _lighter(rgb), 1.0)
            s[estimate_bound(group, a, "minus")] = ("estimate -3 sigma", _lighter(rgb), 1.0)
    s[f"{SPEED}/truth"] = ("true speed [m/s]", _TRUTH_RGB, 1.5)
    s[f"{SPEED}/radar"] = ("radar [m/s]", (38, 110, 210), 1.0)
    s[f"{SPEED}/odometer"] = ("odometer [m/s]", (230, 120, 20), 1.0)
    s[f"{HEIGHT}/truth"] = ("true height [m]", _TRUTH_RGB, 1.5)
    s[f"{HEIGHT}/baro"] = ("baro [m]", (150, 60, 200), 1.0)
    for w, rgb in zip(
        WHEELS, ((220, 50, 47), (230, 150, 20), (38, 110, 210), (60, 160, 60)), strict=False
    ):
        s[f"{WHEEL_SLIP}/{w}"] = (f"{w} slip ratio [-]", rgb, 1.0)
    s[f"{SIDE_SLIP}/angle"] = ("side-slip angle [deg]", (150, 60, 200), 1.5)
    s[f"{REJECTED}/total"] = ("rejected updates (total) [count]", (220, 50, 47), 1.5)
    for a in AXES_XYZ:
        s[f"{IMU_RATE}/{a}"] = (f"gyro {a} [deg/s]", _AXIS_RGB[a], 1.0)
        s[f"{IMU_FORCE}/{a}"] = (f"accelerometer {a} [m/s^2]", _AXIS_RGB[a], 1.0)
    for name, rgb in zip(TEST_RATIO_MEASUREMENTS, _RATIO_RGB, strict=True):
        s[ratio_series(name)] = (f"{_RATIO_LABEL[name]} test ratio [-]", rgb, 1.5)
    s[f"{TEST_RATIO}/limit_normal"] = ("0.5: normal below", _GREY, 1.0)
    s[f"{TEST_RATIO}/limit_reject"] = ("1.0: rejected above", _TRUTH_RGB, 1.0)
    s[f"{VIBRATION_CONING}/metric"] = (
        "coning |dtheta_prev x dtheta| [urad^2]",
        (150, 60, 200),
        1.5,
    )
    s[f"{VIBRATION_HF_ANGLE}/metric"] = (
        "HF delta angle |dtheta - dtheta_prev| [urad]",
        (38, 110, 210),
        1.5,
    )
    s[f"{VIBRATION_HF_VELOCITY}/metric"] = (
        "HF delta velocity |dv - dv_prev| [mm/s]",
        (230, 120, 20),
        1.5,
    )
    return s


_RATIO_RGB = ((150, 60, 200), (38, 110, 210), (220, 50, 47), (60, 160, 60))
_RATIO_LABEL = {
    "attitude": "attitude difference",
    "velocity": "velocity difference",
    "nhc": "constraint",
    "baro": "baro",
}


SERIES = _series_table()
# Entities drawn as markers, not lines: (legend label, RGB colour, marker size). A sample
# the sensor flagged invalid (the radar had no usable return) is not a measurement and is
# not on the sensor's line; its markers show where and what it read.
POINT_SERIES: dict[str, tuple[str, tuple[int, int, int], float]] = {
    f"{SPEED}/radar_no_return": ("radar, no return: not used [m/s]", (220, 50, 47), 3.0),
}

TABS = (
    "Result",
    "Misalignment",
    "Installation",
    "Gyro",
    "Accel",
    "Motion",
    "IMU",
    "Health",
    "Events",
)
FOLLOW_OFFSET_M = (-14.0, -14.0, 8.0)  # eye from the car (w: E, N, U) at the start


@dataclass(frozen=True)
class RunView:
    """What the end of a run tells the blueprint: where to look and what to say.

    ``car_w`` (3,) m, the car's last position in w (None: no physics); ``route_min_w`` /
    ``route_max_w`` (3,) m, the corners of the box around the drawn paths (None: no path);
    ``n_events`` events logged; ``states`` the per-state report of
    :class:`~vehiclesim.output.consistency.StateConsistency` (key -> status, error,
    sigma, ...), or None; ``aiding`` the speed sensor ("radar", "odometer") or None;
    ``plot_ranges`` plot origin -> the y range it opens on
    (:class:`~vehiclesim.output.plot_ranges.SettledRanges`), or None (scaled to fit)."""

    car_w: tuple[float, float, float] | None = None
    route_min_w: tuple[float, float, float] | None = None
    route_max_w: tuple[float, float, float] | None = None
    n_events: int | None = None
    states: Mapping[str, Mapping[str, Any]] | None = None
    aiding: str | None = None
    plot_ranges: Mapping[str, tuple[float, float]] | None = None


def state_verdict(state: Mapping[str, Any] | None) -> str:
    """A few words on whether to trust a state's estimate: "not estimated", "unobserved",
    "OUTSIDE 3 sigma" or "inside 3 sigma" ("" without a verdict)."""
    if not state:
        return ""
    status = state.get("status")
    if status in ("not estimated", "unobserved"):
        return str(status)
    ratio = state.get("error_over_sigma")
    if state.get("warning") or (ratio is not None and abs(ratio) > 3.0):
        return "OUTSIDE 3 sigma"
    if ratio is None:
        return "estimated (no truth)"
    return "inside 3 sigma"


def _state_key(prefix: str, axis: str | None, aiding: str | None) -> str:
    if prefix == "scale_factor":
        return f"{aiding or 'radar'}_scale_factor"
    return f"{prefix}_{axis}"


def _follow_eye(car_w: tuple[float, float, float] | None) -> rrb.EyeControls3D:
    """An orbital eye a few car lengths behind and above the car, tracking its body (the
    body, not the car frame: tracking a frame puts the eye at its origin)."""
    c = np.zeros(3) if car_w is None else np.asarray(car_w, float)
    return rrb.EyeControls3D(
        position=(c + FOLLOW_OFFSET_M).tolist(),
        look_target=c.tolist(),
        eye_up=[0.0, 0.0, 1.0],
        tracking_entity=CAR_BODY,
    )


def route_eye(
    route_min_w: tuple[float, float, float], route_max_w: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Eye position and look target (w, m) for the whole-route view: from the side of the
    route's long axis, raised 40 degrees, about one diagonal of the paths' box away, so
    that every corner lies within 40 degrees of the line of sight across and 20 up or
    down (at 0.6 lengths a trajectory 2 route ran out of the real viewer's frame)."""
    lo, hi = np.asarray(route_min_w, float), np.asarray(route_max_w, float)
    centre = 0.5 * (lo + hi)
    dx, dy = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    extent = max(float(np.hypot(dx, dy)), 50.0)  # the diagonal: a square route fits too
    # look across the long axis: from the south at an east-west route, from the west else
    side = np.array([0.0, -1.0, 0.0]) if dx >= dy else np.array([-1.0, 0.0, 0.0])
    return centre + extent * (0.75 * side + np.array([0.0, 0.0, 0.63])), centre


def _route_eye(view: RunView) -> rrb.EyeControls3D | None:
    if view.route_min_w is None or view.route_max_w is None:
        return None
    eye, target = route_eye(view.route_min_w, view.route_max_w)
    return rrb.EyeControls3D(
        position=eye.tolist(), look_target=target.tolist(), eye_up=[0.0, 0.0, 1.0]
    )


def default_blueprint(view: RunView | None = None, active_tab: int | None = None) -> rrb.Blueprint:
    """The 3D scene (following the car) over a whole-route view on the left; tabs of time
    series on the right. Without ``view`` (a run starting): the time cursor follows the
    newest data and the Misalignment tab is open. With it (a finished run): the Result
    tab is open, the route view frames the route, the plot names say which estimates to
    trust and the Events tab counts the events. ``active_tab`` opens another tab (an index
    into :data:`TABS`)."""
    view = view or RunView()
    final = view.route_min_w is not None or view.n_events is not None
    states = view.states or {}
    sensor = view.aiding or "aiding sensor"

    # the whole run on the x axis (the viewer's default follows the cursor in a ~50 s window)
    whole_run = rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
        )
    )

    ranges = view.plot_ranges or {}

    def ts(origin: str, name: str) -> rrb.TimeSeriesView:
        y = ranges.get(origin)
        return rrb.TimeSeriesView(
            origin=origin,
            name=name,
            plot_legend=rrb.PlotLegend("LeftTop"),
            axis_x=whole_run,
            axis_y=None if y is None else rrb.ScalarAxis(range=y, zoom_lock=False),
        )

    def state_plot(group: str, axis: str | None, prefix: str, title: str) -> rrb.TimeSeriesView:
        verdict = state_verdict(states.get(_state_key(prefix, axis, view.aiding)))
        origin = f"{group}/{axis}" if axis else group
        return ts(origin, f"{title}: {verdict}" if verdict else title)

    follow = rrb.Spatial3DView(
        origin=WORLD,
        name=f"Car, followed (paths: {_PATH_LEGEND})",
        eye_controls=_follow_eye(view.car_w),
    )
    route = rrb.Spatial3DView(
        origin=WORLD,
        name=f"Whole route (paths: {_PATH_LEGEND})",
        eye_controls=_route_eye(view),
    )
    result = rrb.TextDocumentView(origin=RESULT, name="Result")
    misalign = rrb.Vertical(
        *(
            ts(f"{MISALIGNMENT}/{a}", f"Misalignment error {a} [arcmin], +/-3 sigma")
            for a in AXES_ENU
        ),
        name="Misalignment",
    )
    install = rrb.Vertical(
        *(
            state_plot(INSTALLATION, a, "installation", f"Installation angle {a} [arcmin]")
            for a in AXES_XYZ
        ),
        state_plot(SCALE_FACTOR, None, "scale_factor", f"{sensor} scale factor [ppm]"),
        name="Installation",
    )
    gyro = rrb.Vertical(
        *(state_plot(GYRO_DRIFT, a, "gyro_drift", f"Gyro drift {a} [deg/h]") for a in AXES_XYZ),
        name="Gyro",
    )
    accel = rrb.Vertical(
        *(
            state_plot(ACCEL_BIAS, a, "accel_bias", f"Accelerometer bias {a} [micro-g]")
            for a in AXES_XYZ
        ),
        name="Accel",
    )
    motion = rrb.Vertical(
        ts(SPEED, "Speed [m/s]"),
        ts(HEIGHT, "Height [m]"),
        ts(WHEEL_SLIP, "Wheel slip ratio [-]"),
        ts(SIDE_SLIP, "Side-slip angle [deg]"),
        name="Motion",
    )
    imu = rrb.Vertical(
        ts(IMU_RATE, "IMU angular rate [deg/s]"),
        ts(IMU_FORCE, "IMU specific force [m/s^2]"),
        name="IMU",
    )
    health = rrb.Vertical(
        ts(TEST_RATIO, "Test ratio NIS / gate (0.5 normal below, 1 rejected above)"),
        ts(REJECTED, "Rejected updates [count]"),
        ts(VIBRATION_CONING, "Coning vibration [urad^2 per IMU interval]"),
        ts(VIBRATION_HF_ANGLE, "High-frequency delta angle [urad per IMU interval]"),
        ts(VIBRATION_HF_VELOCITY, "High-frequency delta velocity [mm/s per IMU interval]"),
        row_shares=[2, 1, 1, 1, 1],
        name="Health",
    )
    n = view.n_events
    events = rrb.TextLogView(
        origin=EVENTS,
        name="Events" if n is None else f"Events ({n})",
        # one entity: its path says nothing, the body needs the width
        columns=rrb.TextLogColumns(
            text_log_columns=[
                rrb.components.TextLogColumn("EntityPath", visible=False),
                rrb.components.TextLogColumn("LogLevel"),
                rrb.components.TextLogColumn("Body"),
            ]
        ),
    )
    tabs = (result, misalign, install, gyro, accel, motion, imu, health, events)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(follow, route, row_shares=[3, 2]),
            rrb.Tabs(
                *tabs, active_tab=active_tab if active_tab is not None else (0 if final else 1)
            ),
            column_shares=[45, 55],
        ),
        rrb.TimePanel(state="collapsed", play_state="following"),
        collapse_panels=True,
    )


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Scalar-first quaternions (..., 4) -> Rerun's scalar-last order."""
    return np.asarray(q_wxyz, dtype=np.float64)[..., [1, 2, 3, 0]]


class _Path:
    """A growing path sent as line-strip segments, so the file grows linearly.

    Each closed segment is a new entity logged at the time of its last point; with
    latest-at semantics all earlier segments stay visible, so scrubbing the timeline
    shows the path as it was (to within one segment)."""

    __slots__ = ("last_t", "n_segments", "points", "start_t")

    def __init__(self) -> None:
        self.points: list[tuple[float, float, float]] = []
        self.last_t = -math.inf
        self.start_t = math.nan
        self.n_segments = 0


class Recorder:
    """Streams a run to an ``.rrd`` file. Use as a context manager (closes on exceptions).

    ``send_interval_s``: wall seconds between column sends + flushes (the most a killed
    run loses). ``path_min_dt_s``: simulated seconds between kept path points.
    ``path_segment_s``: simulated seconds per path segment. ``optimize``: merge the
    finished file's chunks on close (:func:`optimize_rrd`)."""

    def __init__(
        self,
        path: str | Path,
        application_id: str = "vehiclesim",
        blueprint: rrb.Blueprint | None = None,
        *,
        recording_name: str | None = None,
        send_interval_s: float = 1.0,
        path_min_dt_s: float = 0.1,
        path_segment_s: float = 10.0,
        optimize: bool = True,
    ) -> None:
        self.path = Path(path)
        self._optimize = optimize
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(application_id)
        self._rec.save(self.path, default_blueprint=blueprint or default_blueprint())
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._send_interval_s = send_interval_s
        self._path_min_dt_s = path_min_dt_s
        self._path_segment_s = path_segment_s
        self._last_send = time.monotonic()
        self._scalars: dict[str, tuple[list[float], list[float]]] = {}
        self._pose_t: list[float] = []
        self._pose_p: list[np.ndarray] = []
        self._pose_q: list[np.ndarray] = []
        self._paths: dict[str, _Path] = {}
        self._styled: set[str] = set()
        self._closed = False
        self.rows_sent = 0  # scalar and pose rows handed to rerun so far
        for entity, (label, rgb, width) in SERIES.items():
            self._style(entity, label, rgb, width)
        for entity, (label, rgb, size) in POINT_SERIES.items():
            self._rec.log(
                entity,
                rr.SeriesPoints(
                    colors=[rgb], names=[label], marker_sizes=[size], markers=["cross"]
                ),
                static=True,
            )
            self._styled.add(entity)

    # --- static content -----------------------------------------------------------
    def _style(self, entity: str, label: str, rgb: tuple[int, int, int], width: float) -> None:
        self._rec.log(
            entity, rr.SeriesLines(colors=[rgb], names=[label], widths=[width]), static=True
        )
        self._styled.add(entity)

    def style_series(
        self, entity: str, label: str, rgb: tuple[int, int, int], width: float = 1.5
    ) -> None:
        """Label and colour a scalar entity not in :data:`SERIES` (call once, before use)."""
        self._style(entity, label, rgb, width)

    def log_static_terrain(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        colors: np.ndarray | None = None,
        tile: int = 0,
    ) -> None:
        """Terrain mesh tile in w. ``vertices`` (N, 3) m, ``faces`` (M, 3) int vertex
        indices, ``colors`` (N, 3|4) uint8 per vertex (friction patches coloured)."""
        v = np.asarray(vertices, dtype=np.float32)
        f = np.asarray(faces, dtype=np.uint32)
        mesh = rr.Mesh3D(
            vertex_positions=v,
            triangle_indices=f,
            vertex_normals=vertex_normals(v, f),
            vertex_colors=None if colors is None else np.asarray(colors, dtype=np.uint8),
        )
        self._rec.log(f"{TERRAIN}/tile_{tile:03d}", mesh, static=True)

    def log_car_box(
        self,
        half_sizes: np.ndarray,
        center_m: np.ndarray = (0.0, 0.0, 0.0),
        color: tuple[int, int, int] = (230, 180, 30),
    ) -> None:
        """The car body as a box in the m frame (RFU, origin at the rear axle centre):
        ``half_sizes`` (3,) m along x right, y forward, z up; ``center_m`` (3,) m."""
        self._rec.log(
            CAR_BODY,
            rr.Boxes3D(
                half_sizes=[half_sizes], centers=[center_m], colors=[color], fill_mode="solid"
            ),
            static=True,
        )
        self._rec.log(CAR, rr.TransformAxes3D(float(max(half_sizes)) * 0.8), static=True)

    def log_document(self, entity: str, markdown: str) -> None:
        """A static markdown document (replaces an earlier one at ``entity``)."""
        self._rec.log(
            entity, rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True
        )

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Replace the layout the viewer opens the file with (active and default)."""
        self._rec.send_blueprint(blueprint, make_active=True, make_default=True)

    # --- per-step content (buffered) ----------------------------------------------
    def log_scalars(self, t: float, values: Mapping[str, float]) -> None:
        """Buffer one value per entity at simulated time ``t`` (s)."""
        buf = self._scalars
        for entity, value in values.items():
            b = buf.get(entity)
            if b is None:
                b = buf[entity] = ([], [])
            b[0].append(t)
            b[1].append(value)
        self._maybe_send()

    def log_pose(self, t: float, p_w: np.ndarray, q_m_w: np.ndarray) -> None:
        """Buffer the car pose: m-frame origin ``p_w`` (3,) m in w and ``q_m_w`` (4,)
        scalar first (rotates m vectors into w)."""
        self._pose_t.append(t)
        self._pose_p.append(p_w)
        self._pose_q.append(q_m_w)
        self._maybe_send()

    def log_path_point(self, t: float, name: str, p_w: np.ndarray) -> None:
        """Append a point (3,) m in w to the path ``name`` (one of PATH_NAMES or any)."""
        path = self._paths.get(name)
        if path is None:
            path = self._paths[name] = _Path()
        if t - path.last_t < self._path_min_dt_s:
            return
        if not path.points:
            path.start_t = t
        path.points.append((float(p_w[0]), float(p_w[1]), float(p_w[2])))
        path.last_t = t
        if t - path.start_t >= self._path_segment_s:
            self._send_path(name, path)

    def log_event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text event (slip, jump, rejected update, sensor fault) at time ``t`` (s);
        ``level`` one of TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL."""
        self._rec.set_time("sim_time", duration=t)
        self._rec.log(EVENTS, rr.TextLog(text, level=level))

    # --- sending --------------------------------------------------------------------
    def _maybe_send(self) -> None:
        now = time.monotonic()
        if now - self._last_send >= self._send_interval_s:
            self.flush()

    def _send_path(self, name: str, path: _Path) -> None:
        if len(path.points) < 2:
            return
        rgb = _PATH_RGB.get(name, (200, 200, 200))
        self._rec.set_time("sim_time", duration=path.last_t)
        self._rec.log(
            f"{PATHS}/{name}/seg_{path.n_segments:05d}",
            rr.LineStrips3D(
                [path.points],
                colors=[rgb],
                radii=rr.Radius.ui_points(_PATH_WIDTH.get(name, 1.5)),
            ),
        )
        path.n_segments += 1
        # The next segment starts where this one ended, so the drawn path is unbroken.
        path.points = [path.points[-1]]
        path.start_t = path.last_t

    def _send_buffers(self) -> None:
        for entity, (ts, vs) in self._scalars.items():
            if not ts:
                continue
            t = np.asarray(ts, dtype=np.float64)
            v = np.asarray(vs, dtype=np.float64)
            ok = np.isfinite(v)
            if not ok.all():
                t, v = t[ok], v[ok]
            if t.size:
                self._rec.send_columns(
                    entity,
                    indexes=[rr.TimeColumn("sim_time", duration=t)],
                    columns=rr.Scalars.columns(scalars=v),
                )
                self.rows_sent += t.size
            ts.clear()
            vs.clear()
        if self._pose_t:
            q = _xyzw(np.asarray(self._pose_q))
            self._rec.send_columns(
                CAR,
                indexes=[rr.TimeColumn("sim_time", duration=np.asarray(self._pose_t))],
                columns=rr.Transform3D.columns(
                    translation=np.asarray(self._pose_p, dtype=np.float64), quaternion=q
                ),
            )
            self.rows_sent += len(self._pose_t)
            self._pose_t.clear()
            self._pose_p.clear()
            self._pose_q.clear()

    def flush(self) -> None:
        """Send everything buffered and flush the file sink (blocks until written)."""
        if self._closed:
            return
        self._send_buffers()
        self._rec.flush()
        self._last_send = time.monotonic()

    def close(self) -> None:
        """Send what is left (paths too), flush and finish the file, then merge its
        chunks (:func:`optimize_rrd`) when ``optimize`` was asked for. Idempotent."""
        if self._closed:
            return
        try:
            for name, path in self._paths.items():
                self._send_path(name, path)
            self._send_buffers()
            self._rec.flush()
        finally:
            self._closed = True
            self._rec.disconnect()
        if self._optimize:
            optimize_rrd(self.path)  # False: the streamed file stays, readable as it is

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def optimize_rrd(path: Path, timeout_s: float = 600.0) -> bool:
    """Rewrite a finished recording with its chunks merged (``rerun rrd optimize``, the
    CLI rerun-sdk ships): a streamed file holds one small chunk per series per send,
    each with its own schema, and merging them takes a 600 s run's file from about 31 to
    20 MB. The merged file is written beside the original and replaces it only when
    complete, so a failure or a kill leaves the streamed file as it was. Returns False
    (file unchanged) when the CLI fails."""
    tmp = path.with_name(path.name + ".optimizing")
    cmd = [sys.executable, "-m", "rerun_cli", "rrd", "optimize", str(path), "-o", str(tmp)]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
        if done.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.SubprocessError):
        return False
    finally:
        tmp.unlink(missing_ok=True)


# --- the run's sink ---------------------------------------------------------------------

RAW_IMU_RATE_HZ = 25.0  # raw IMU signals in the Signals tab: enough to see bounce and turns
POSE_RATE_HZ = 25  # car pose and truth signals
SLIDE_SIDE_SLIP_DEG = 2.0  # an event when the side slip exceeds this ...
SLIDE_MIN_SPEED_MPS = 2.0  # ... at more than this speed


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (N, 3) of a mesh's vertices (N, 3), the area-weighted mean of their
    faces' (M, 3) normals, turned upward (+z): the viewer shades the relief with them."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.zeros_like(v)
    if len(f):
        face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        face_n *= np.where(face_n[:, 2:3] < 0.0, -1.0, 1.0)  # either winding: upward
        for k in range(3):
            np.add.at(n, f[:, k], face_n)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(norm > 0.0, n / np.where(norm > 0.0, norm, 1.0), (0.0, 0.0, 1.0))
    return n.astype(np.float32)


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


def _state_scalars(
    out: dict[str, float], group: str, axis: str | None, value: float, sigma: float
) -> None:
    out[estimate_path(group, axis)] = float(value)
    out[estimate_bound(group, axis, "plus")] = float(value + 3.0 * sigma)
    out[estimate_bound(group, axis, "minus")] = float(value - 3.0 * sigma)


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
    for i, ax in enumerate(AXES_ENU):
        if err is not None:
            out[misalignment_error(ax)] = float(err[i] * am)
        out[misalignment_bound(ax, "plus")] = float(3 * est.phi_sigma[i] * am)
        out[misalignment_bound(ax, "minus")] = float(-3 * est.phi_sigma[i] * am)
    for group, values, sigmas, scale in (
        (INSTALLATION, est.alpha, est.alpha_sigma, am),
        (GYRO_DRIFT, est.eps, est.eps_sigma, RADPS_TO_DEGPH),
        (ACCEL_BIAS, est.nabla, est.nabla_sigma, MPS2_TO_UG),
    ):
        for i, ax in enumerate(AXES_XYZ):
            _state_scalars(out, group, ax, values[i] * scale, sigmas[i] * scale)
    if true is not None:
        alpha = true.alpha if installation_true is None else installation_true
        for i, ax in enumerate(AXES_XYZ):
            out[truth_path(INSTALLATION, ax)] = float(alpha[i] * am)
            out[truth_path(GYRO_DRIFT, ax)] = float(true.eps[i] * RADPS_TO_DEGPH)
            out[truth_path(ACCEL_BIAS, ax)] = float(true.nabla[i] * MPS2_TO_UG)
    _state_scalars(out, SCALE_FACTOR, None, est.dK * 1e6, est.dK_sigma * 1e6)
    if estimate.dk_true is not None:
        out[truth_path(SCALE_FACTOR)] = float(estimate.dk_true * 1e6)
    out[f"{REJECTED}/total"] = float(sum(est.rejected.values()))
    health = getattr(estimate, "health", None)
    if health is not None:
        for name, r in health.test_ratio.items():
            out[ratio_series(name)] = float(r)  # NaN (no update since the last): a gap
        for key, value in TEST_RATIO_LIMITS.items():
            out[f"{TEST_RATIO}/{key}"] = value
        coning, hf_angle, hf_velocity = health.vibration
        out[f"{VIBRATION_CONING}/metric"] = float(coning) * 1e12
        out[f"{VIBRATION_HF_ANGLE}/metric"] = float(hf_angle) * 1e6
        out[f"{VIBRATION_HF_VELOCITY}/metric"] = float(hf_velocity) * 1e3
    return out


class RecordingSink:
    """Streams a run into ``recording.rrd``: car pose, terrain, paths, sensor signals,
    estimates against truth and their 3-sigma bounds, events (see
    :class:`vehiclesim.pipeline.frames.Sink`)."""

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
        self._lo = np.full(3, np.inf)
        self._hi = np.full(3, -np.inf)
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
        if truth is None or truth.row is None:
            return
        if self._n_frames % self._pose_every == 0:
            self._log_pose(truth)
        self._n_frames += 1
        self._log_physics_events(frame.t, truth.row)

    def _log_message(self, msg: Any) -> None:
        if hasattr(msg, "dtheta_b"):  # IMU: raw signals, increments / interval
            self._n_imu += 1
            if self._n_imu % self._imu_per_raw == 0:
                rate = np.degrees(np.asarray(msg.dtheta_b)) / self._imu_dt
                force = np.asarray(msg.dv_b) / self._imu_dt
                values = {f"{IMU_RATE}/{ax}": float(rate[i]) for i, ax in enumerate(AXES_XYZ)}
                values.update(
                    {f"{IMU_FORCE}/{ax}": float(force[i]) for i, ax in enumerate(AXES_XYZ)}
                )
                self.rec.log_scalars(msg.t, values)
        elif hasattr(msg, "speed"):
            name = msg.source if msg.valid else f"{msg.source}_no_return"
            self.rec.log_scalars(msg.t, {f"{SPEED}/{name}": msg.speed})
        else:
            self.rec.log_scalars(msg.t, {f"{HEIGHT}/baro": msg.height})

    def _log_pose(self, truth: Any) -> None:
        row = truth.row
        self._s_travelled += float(np.linalg.norm(row.v_n[:2])) * self._pose_every * self._pose_dt
        if self._tiles is not None:
            self._tiles.update(self.rec, self._s_travelled)
        self._car_w = np.asarray(truth.car_w, dtype=np.float64)
        self.rec.log_pose(row.t, truth.car_w, quat_from_rotation_matrix(truth.C_m_w))
        values = {
            f"{WHEEL_SLIP}/{w}": float(row.wheels.slip_ratio[i]) for i, w in enumerate(WHEELS)
        }
        values[f"{SIDE_SLIP}/angle"] = row.side_slip_deg
        values[f"{SPEED}/truth"] = float(row.C_m_n[:, 1] @ row.v_n)
        self.rec.log_scalars(row.t, values)

    def _log_physics_events(self, t: float, row: Any) -> None:
        """Take-off and landing; a slide's start and end."""
        if row.airborne != self._airborne:
            self._event(
                t,
                "jump: all wheels off the ground" if row.airborne else "landing",
                "WARN" if row.airborne else "INFO",
            )
            self._airborne = row.airborne
        slide = (
            abs(row.side_slip_deg) > SLIDE_SIDE_SLIP_DEG
            and float(np.hypot(*row.v_n[:2])) > SLIDE_MIN_SPEED_MPS
        )
        if slide != self._sliding:
            self._event(
                t,
                f"side slip {row.side_slip_deg:+.1f} deg" if slide else "side slip over",
                "WARN" if slide else "INFO",
            )
            self._sliding = slide

    def _event(self, t: float, text: str, level: str) -> None:
        self.rec.log_event(t, text, level)
        self._n_events += 1

    def _path_point(self, t: float, name: str, p_w: np.ndarray) -> None:
        p = np.asarray(p_w, dtype=np.float64)
        if np.isfinite(p).all():
            self._lo = np.minimum(self._lo, p)
            self._hi = np.maximum(self._hi, p)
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
            bounded = bool(np.isfinite(self._lo).all())
            self.rec.send_blueprint(
                default_blueprint(
                    RunView(
                        car_w=None if self._car_w is None else tuple(self._car_w.tolist()),
                        route_min_w=tuple(self._lo.tolist()) if bounded else None,
                        route_max_w=tuple(self._hi.tolist()) if bounded else None,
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
        f"Paths in the 3D views: {_PATH_LEGEND}.",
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
