"""Entity paths and plot names of the Rerun recording (no rerun import).

The recording, the run pipeline that fills it, the tests that read it back and the
blueprint all name entities through this module, so importing it costs nothing and the
names cannot drift. Units are in the comments: every plotted series is in the unit of
its legend (arcmin, deg/h, micro-g, ppm, m/s, m, deg).
"""

from __future__ import annotations

from vehiclesim.truth.types import WHEEL_NAMES

WORLD = "world"
TERRAIN = "world/terrain"  # Mesh3D tiles: world/terrain/tile_000, ...
CAR = "world/car"  # Transform3D: m frame (rear axle centre, RFU) in w
CAR_BODY = "world/car/body"  # static Boxes3D in the m frame
PATHS = "world/paths"  # LineStrips3D segments: world/paths/<name>/seg_00000, ...
PATH_NAMES = ("truth", "sins", "dr")
EVENTS = "events"  # TextLog
RESULT = "result"  # static TextDocument (markdown): the run's answer, written at the end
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
# The aiding sensor's (radar or odometer) scale factor error: /estimate|truth, ppm.
SCALE_FACTOR = "plots/scale_factor"
GYRO_DRIFT = "plots/gyro_drift"  # /<x|y|z>/estimate|truth, deg/h
ACCEL_BIAS = "plots/accel_bias"  # /<x|y|z>/estimate|truth, micro-g
SPEED = "plots/speed"  # /radar|odometer|truth, m/s; /radar_no_return: invalid samples
HEIGHT = "plots/height"  # /baro|truth, m
WHEEL_SLIP = "plots/wheel_slip"  # /<wheel>, slip ratio (-)
SIDE_SLIP = "plots/side_slip"  # /angle, deg
REJECTED = "plots/rejected_updates"  # /total, count
IMU_RATE = "plots/imu_rate"  # /<x|y|z>, deg/s: gyro increments / interval (IMU frame)
IMU_FORCE = "plots/imu_specific_force"  # /<x|y|z>, m/s^2: accelerometer increments / interval

# Health (align.health): innovation test ratios NIS / gate and IMU vibration metrics.
TEST_RATIO = "plots/test_ratio"  # /<measurement> (-), /limit_normal 0.5, /limit_reject 1.0
TEST_RATIO_MEASUREMENTS = ("attitude", "velocity", "nhc", "baro")
TEST_RATIO_LIMITS = {"limit_normal": 0.5, "limit_reject": 1.0}
VIBRATION = "plots/vibration"
VIBRATION_CONING = "plots/vibration/coning"  # /metric, micro-rad^2 per IMU interval
VIBRATION_HF_ANGLE = "plots/vibration/hf_delta_angle"  # /metric, micro-rad per IMU interval
VIBRATION_HF_VELOCITY = "plots/vibration/hf_delta_velocity"  # /metric, mm/s per IMU interval


def ratio_series(measurement: str) -> str:
    """Entity of a measurement's test ratio (attitude, velocity, nhc, baro), NIS / gate."""
    return f"{TEST_RATIO}/{measurement}"


def estimate(group: str, axis: str | None = None) -> str:
    """Entity of an estimate in ``group`` (INSTALLATION, GYRO_DRIFT, ...), optional axis."""
    return f"{group}/{axis}/estimate" if axis else f"{group}/estimate"


def truth(group: str, axis: str | None = None) -> str:
    """Entity of the truth matching :func:`estimate`."""
    return f"{group}/{axis}/truth" if axis else f"{group}/truth"


def estimate_bound(group: str, axis: str | None, sign: str) -> str:
    """Entity of the estimate + 3 sigma (``sign="plus"``) or - 3 sigma of :func:`estimate`."""
    return f"{group}/{axis}/{sign}_3sigma" if axis else f"{group}/{sign}_3sigma"
