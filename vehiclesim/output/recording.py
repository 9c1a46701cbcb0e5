"""The Rerun recording of a run: the one module of the project that imports rerun.

A :class:`Recorder` streams to an ``.rrd`` file from the first step (a file sink; nothing
is held until the end). One timeline, ``sim_time``, in simulated seconds.

Cost model (rerun-sdk 0.41, measured, DESIGN.md section 8): one ``log`` call costs
30-95 us, so per-step data (scalars, poses) is buffered in Python lists and sent as
columns (``send_columns``) about once a second of wall time, followed by ``flush()``:
a killed run loses at most about that second. Rare data (events, terrain, paths) is
logged directly.

Inputs are plain arrays in the project's conventions (``align`` docstring): positions in
the PyBullet world w (x East, y North, z Up, metres), quaternions scalar first
``[w, x, y, z]``. Rerun wants ``[x, y, z, w]``; the conversion happens here only.

Entity paths are module constants so the runner, the tests and the blueprint agree.
Every scalar series is its own entity holding one value per row; its label, colour and
unit are set once by static ``SeriesLines`` (see :data:`SERIES`). A value that is not
finite (e.g. a truth that does not exist) is dropped from the column, leaving a gap.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from vehiclesim.truth.types import WHEEL_NAMES

# --- entity paths -----------------------------------------------------------------
WORLD = "world"
TERRAIN = "world/terrain"  # Mesh3D tiles: world/terrain/tile_000, ...
CAR = "world/car"  # Transform3D: m frame (rear axle centre, RFU) in w
CAR_BODY = "world/car/body"  # static Boxes3D in the m frame
PATHS = "world/paths"  # LineStrips3D segments: world/paths/<name>/seg_00000, ...
PATH_NAMES = ("truth", "sins", "dr")
EVENTS = "events"  # TextLog
PLOTS = "plots"

AXES_ENU = ("east", "north", "up")
AXES_XYZ = ("x", "y", "z")
WHEELS = WHEEL_NAMES  # fl, fr, rl, rr

# Misalignment estimation error (true residual SINS attitude error) and the filter's bounds.
MISALIGNMENT = "plots/misalignment_error"


def misalignment_error(axis: str) -> str:
    """Entity of the misalignment estimation error about ``axis`` (east/north/up), arcmin."""
    return f"{MISALIGNMENT}/{axis}/error"


def misalignment_bound(axis: str, sign: str) -> str:
    """Entity of the filter's +3 sigma (``sign="plus"``) or -3 sigma bound, arcmin."""
    return f"{MISALIGNMENT}/{axis}/{sign}_3sigma"


INSTALLATION = "plots/installation_angle"  # /<x|y|z>/estimate|truth, arcmin
RADAR_SCALE = "plots/radar_scale_factor"  # /estimate|truth, ppm
GYRO_DRIFT = "plots/gyro_drift"  # /<x|y|z>/estimate|truth, deg/h
ACCEL_BIAS = "plots/accel_bias"  # /<x|y|z>/estimate|truth, micro-g
SPEED = "plots/speed"  # /radar|odometer|truth, m/s
HEIGHT = "plots/height"  # /baro|truth, m
WHEEL_SLIP = "plots/wheel_slip"  # /<wheel>, slip ratio (-)
SIDE_SLIP = "plots/side_slip"  # /angle, deg
REJECTED = "plots/rejected_updates"  # /total, count
IMU_RATE = "plots/imu_rate"  # /<x|y|z>, deg/s: gyro increments / interval (IMU frame)
IMU_FORCE = "plots/imu_specific_force"  # /<x|y|z>, m/s^2: accelerometer increments / interval


def estimate(group: str, axis: str | None = None) -> str:
    """Entity of an estimate in ``group`` (INSTALLATION, GYRO_DRIFT, ...), optional axis."""
    return f"{group}/{axis}/estimate" if axis else f"{group}/estimate"


def truth(group: str, axis: str | None = None) -> str:
    """Entity of the truth matching :func:`estimate`."""
    return f"{group}/{axis}/truth" if axis else f"{group}/truth"


_AXIS_RGB = {
    "x": (220, 50, 47),
    "y": (60, 160, 60),
    "z": (38, 110, 210),
    "east": (220, 50, 47),
    "north": (60, 160, 60),
    "up": (38, 110, 210),
}
_GREY = (150, 150, 150)
_PATH_RGB = {"truth": (40, 200, 40), "sins": (230, 80, 40), "dr": (60, 140, 255)}


def _lighter(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return tuple(int(c + 0.55 * (255 - c)) for c in rgb)  # type: ignore[return-value]


def _series_table() -> dict[str, tuple[str, tuple[int, int, int], float]]:
    """Entity path -> (legend label, RGB colour, line width in UI points)."""
    s: dict[str, tuple[str, tuple[int, int, int], float]] = {}
    for a in AXES_ENU:
        s[misalignment_error(a)] = (f"{a} error [arcmin]", _AXIS_RGB[a], 2.0)
        s[misalignment_bound(a, "plus")] = ("+3 sigma", _GREY, 1.0)
        s[misalignment_bound(a, "minus")] = ("-3 sigma", _GREY, 1.0)
    for group, unit in ((INSTALLATION, "arcmin"), (GYRO_DRIFT, "deg/h"), (ACCEL_BIAS, "ug")):
        for a in AXES_XYZ:
            s[estimate(group, a)] = (f"{a} estimate [{unit}]", _AXIS_RGB[a], 2.0)
            s[truth(group, a)] = (f"{a} truth [{unit}]", _lighter(_AXIS_RGB[a]), 1.5)
    s[estimate(RADAR_SCALE)] = ("estimate [ppm]", _AXIS_RGB["z"], 2.0)
    s[truth(RADAR_SCALE)] = ("truth [ppm]", _lighter(_AXIS_RGB["z"]), 1.5)
    s[f"{SPEED}/truth"] = ("true speed [m/s]", (40, 40, 40), 1.5)
    s[f"{SPEED}/radar"] = ("radar [m/s]", (38, 110, 210), 1.0)
    s[f"{SPEED}/odometer"] = ("odometer [m/s]", (230, 120, 20), 1.0)
    s[f"{HEIGHT}/truth"] = ("true height [m]", (40, 40, 40), 1.5)
    s[f"{HEIGHT}/baro"] = ("baro [m]", (150, 60, 200), 1.0)
    for w, rgb in zip(WHEELS, ((220, 50, 47), (230, 150, 20), (38, 110, 210), (60, 160, 60))):
        s[f"{WHEEL_SLIP}/{w}"] = (f"{w} slip ratio [-]", rgb, 1.0)
    s[f"{SIDE_SLIP}/angle"] = ("side-slip angle [deg]", (150, 60, 200), 1.5)
    s[f"{REJECTED}/total"] = ("rejected updates (total)", (220, 50, 47), 1.5)
    for a in AXES_XYZ:
        s[f"{IMU_RATE}/{a}"] = (f"gyro {a} [deg/s]", _AXIS_RGB[a], 1.0)
        s[f"{IMU_FORCE}/{a}"] = (f"accelerometer {a} [m/s^2]", _AXIS_RGB[a], 1.0)
    return s


SERIES = _series_table()


def default_blueprint() -> rrb.Blueprint:
    """3D scene and event log on the left; tabs of time series on the right."""

    # the whole run on the x axis (the viewer's default follows the cursor in a ~50 s window)
    whole_run = rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
        )
    )

    def ts(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin=origin, name=name, plot_legend=rrb.PlotLegend("RightTop"), axis_x=whole_run
        )

    scene = rrb.Spatial3DView(
        origin=WORLD,
        name="Scene (w: x East, y North, z Up)",
        # No tracking_entity: tracking puts the eye inside the car box (seen in the viewer);
        # the default eye frames the whole scene. Double-click the car in the viewer to follow it.
    )
    misalign = rrb.Vertical(
        *(
            ts(f"{MISALIGNMENT}/{a}", f"Misalignment error {a} [arcmin], +/-3 sigma")
            for a in AXES_ENU
        ),
        name="Misalignment",
    )
    install = rrb.Vertical(
        *(ts(f"{INSTALLATION}/{a}", f"Installation angle {a} [arcmin]") for a in AXES_XYZ),
        name="Installation",
    )
    sensor_err = rrb.Vertical(
        ts(RADAR_SCALE, "Radar scale factor [ppm]"),
        ts(GYRO_DRIFT, "Gyro drift [deg/h]"),
        ts(ACCEL_BIAS, "Accelerometer bias [micro-g]"),
        name="Sensor errors",
    )
    signals = rrb.Vertical(
        ts(SPEED, "Speed [m/s]"),
        ts(IMU_RATE, "IMU angular rate [deg/s]"),
        ts(IMU_FORCE, "IMU specific force [m/s^2]"),
        ts(HEIGHT, "Height [m]"),
        ts(WHEEL_SLIP, "Wheel slip ratio"),
        ts(SIDE_SLIP, "Side-slip angle [deg]"),
        ts(REJECTED, "Rejected updates"),
        name="Signals",
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, rrb.TextLogView(origin=EVENTS, name="Events"), row_shares=[3, 1]),
            rrb.Tabs(misalign, install, sensor_err, signals, active_tab=0),
            column_shares=[1, 1],
        ),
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
    ``path_segment_s``: simulated seconds per path segment."""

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
    ) -> None:
        self.path = Path(path)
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
        mesh = rr.Mesh3D(
            vertex_positions=np.asarray(vertices, dtype=np.float32),
            triangle_indices=np.asarray(faces, dtype=np.uint32),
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
            rr.LineStrips3D([path.points], colors=[rgb], radii=rr.Radius.ui_points(1.5)),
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
        """Send what is left (paths too), flush and finish the file. Idempotent."""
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
