"""The viewer's layout of a run: tabs, plots, colours, the 3D views' eyes, the verdicts.

:func:`default_blueprint` builds the Rerun blueprint a recording opens with: while a run
goes, the time cursor follows the newest data on the Misalignment tab; at its end (a
:class:`RunView`), the Result tab, the whole-route view framing the paths and plot names
that say which estimates to trust (:func:`state_verdict`). :data:`SERIES` gives every
scalar series its legend label, colour and width, which the recorder sends once as
static ``SeriesLines``. Positions in the PyBullet world w (x East, y North, z Up, m).
Entity paths come from :mod:`vehiclesim.output.paths`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun.blueprint as rrb

from vehiclesim.output.paths import (
    ACCEL_BIAS,
    AXES_ENU,
    AXES_XYZ,
    CAR_BODY,
    EVENTS,
    GYRO_DRIFT,
    HEIGHT,
    IMU_FORCE,
    IMU_RATE,
    INSTALLATION,
    MISALIGNMENT,
    REJECTED,
    RESULT,
    SCALE_FACTOR,
    SIDE_SLIP,
    SPEED,
    TEST_RATIO,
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
PATH_RGB = {"truth": (245, 245, 245), "sins": (240, 60, 60), "dr": (40, 190, 255)}
PATH_WIDTH = {"truth": 4.0, "sins": 2.5, "dr": 1.2}  # UI points
PATH_LEGEND = "truth white, SINS red, DR cyan"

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
        name=f"Car, followed (paths: {PATH_LEGEND})",
        eye_controls=_follow_eye(view.car_w),
    )
    route = rrb.Spatial3DView(
        origin=WORLD,
        name=f"Whole route (paths: {PATH_LEGEND})",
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
