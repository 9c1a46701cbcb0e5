"""``log.json``, the metadata of a sensor log: its schema (typed), the check that a
user's file follows it, and the errors and issues the log reader reports.

Every check names the file and the field and says what is allowed; ``NaN`` and
``Infinity`` (which Python's json module would accept) are refused.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from align.strapdown import NavState

FORMAT_NAME = "radar-align-sensor-log"
FORMAT_VERSION = 1


class LogFormatError(ValueError):
    """A log file that cannot be parsed; the message names file, line and column."""


@dataclass(frozen=True, slots=True)
class LogIssue:
    """A defect found while reading a log (the data were still usable).

    kind : "nan" | "out_of_order" | "duplicate" | "gap" | "missing_file" | "truncated"
    line : 1-based line in the file (the header is line 1); 0 for whole-file issues
    """

    file: str
    line: int
    kind: str
    detail: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        return f"{where}: {self.kind}: {self.detail}"


class SensorInfo(TypedDict, total=False):
    """One sensor's entry in ``log.json``: rate (Hz) and, for IMU and radar, the lever arm
    (m, m frame from the rear-axle centre)."""

    rate_hz: float
    lever_arm_m: list[float]


class OriginInfo(TypedDict):
    """Approximate start position (deg, deg, m): stands for an external position fix."""

    lat_deg: float
    lon_deg: float
    h_m: float


class NavInfo(TypedDict):
    """A navigation state in ``log.json`` (SI, radians; ``C_b_n`` row-major 3x3)."""

    t: float
    C_b_n: list[list[float]]
    v_n: list[float]
    lat: float
    lon: float
    h: float


class LogMetadata(TypedDict, total=False):
    """``log.json``: what the aligner needs besides the samples. ``format``,
    ``format_version`` and ``sensors`` are always there; a live run adds its scenario,
    seed, the filter settings (``aligner_config``), the filter's model of each speed
    sensor (``speed_sensor_models``: per source, the :data:`SPEED_MODEL_SETTINGS` that
    aiding with it takes, so a log of a radar-aided run aligns with the odometer's own
    model) and the coarse alignment (``initial_nav`` or ``coarse_s``); the reader adds
    ``issues``."""

    format: str
    format_version: int
    scenario: str
    units_and_frames: dict[str, str]
    columns: dict[str, list[str]]
    sensors: dict[str, SensorInfo]
    origin: OriginInfo
    initial_nav: NavInfo
    coarse_s: float
    seed: int
    ideal_sensors: bool
    aligner_config: dict[str, object]
    speed_sensor_models: dict[str, dict[str, object]]
    issues: list[LogIssue]


SPEED_MODEL_SETTINGS = (
    "speed_noise",
    "speed_rate_hz",
    "scale_factor_sigma",
    "scale_factor_tau",
    "r_sensor_m",
)
"""The filter settings that belong to the aiding speed sensor rather than to the filter."""


def load_json(path: Path) -> Any:
    """A JSON file, refusing NaN and Infinity; LogFormatError naming line and column."""

    def no_constant(name: str) -> None:
        raise LogFormatError(
            f"{path}: {name} is not a JSON number (write null, or a finite number)"
        )

    if path.is_dir():
        raise LogFormatError(f"{path}: a folder, expected a JSON file")
    try:
        return json.loads(path.read_bytes().decode("utf-8"), parse_constant=no_constant)
    except UnicodeDecodeError as err:
        raise LogFormatError(f"{path}: byte {err.start} is not UTF-8 text; expected JSON") from None
    except json.JSONDecodeError as err:
        raise LogFormatError(f"{path}: line {err.lineno}, column {err.colno}: {err.msg}") from None
    except OSError as err:
        raise LogFormatError(f"{path}: cannot read it ({err.strerror})") from None


def _number(
    value: Any, where: str, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False
) -> float:
    """``value`` as a float if it is a finite number in [lo, hi] ((lo, hi] if ``lo_open``)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and (value > lo or (value == lo and not lo_open)) and value <= hi:
        return float(value)
    limits = [f"{'>' if lo_open else '>='} {lo:g}"] if math.isfinite(lo) else []
    limits += [f"<= {hi:g}"] if math.isfinite(hi) else []
    allowed = " ".join(["a finite number", " and ".join(limits)]).strip()
    raise LogFormatError(f"{where} = {value!r}: expected {allowed}")


def _vector(value: Any, where: str, n: int) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise LogFormatError(f"{where} = {value!r}: expected a list of {n} finite numbers")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def check_metadata(meta: Any, path: Path | str = "log.json") -> LogMetadata:
    """``meta`` checked against the ``log.json`` schema (:class:`LogMetadata`): the format,
    sensor rates (> 0 Hz) and lever arms (3 finite numbers, m), the origin (latitude within
    +-89 deg), the initial navigation state (finite; a 3x3 attitude matrix) and the coarse
    period (> 0 s); filter settings must be finite where they are numbers. Raises
    :class:`LogFormatError` naming the field and what is allowed."""
    if not isinstance(meta, dict):
        raise LogFormatError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT_NAME:
        raise LogFormatError(f"{path}: format {meta.get('format')!r}, expected {FORMAT_NAME!r}")
    version = meta.get("format_version", -1)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise LogFormatError(
            f"{path}: format_version {version!r}: this reader knows versions up to {FORMAT_VERSION}"
        )
    _check_sensors(meta.setdefault("sensors", {}), f"{path}: sensors")
    if "origin" in meta:
        _check_origin(meta["origin"], f"{path}: origin")
    if "initial_nav" in meta:
        _check_nav(meta["initial_nav"], f"{path}: initial_nav")
    if "coarse_s" in meta:
        _number(meta["coarse_s"], f"{path}: coarse_s", 0.0, 3600.0, lo_open=True)
    _check_settings(meta.get("aligner_config", {}), f"{path}: aligner_config")
    models = _object(meta.get("speed_sensor_models", {}), f"{path}: speed_sensor_models")
    for source, model in models.items():
        _check_settings(model, f"{path}: speed_sensor_models.{source}")
    return meta


def _object(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise LogFormatError(f"{where} = {value!r}: expected an object")
    return value


def _check_sensors(sensors: Any, where: str) -> None:
    for name, info in _object(sensors, where).items():
        info = _object(info, f"{where}.{name}")
        if "rate_hz" in info:
            _number(info["rate_hz"], f"{where}.{name}.rate_hz", 0.0, 1e5, lo_open=True)
        if "lever_arm_m" in info:
            _vector(info["lever_arm_m"], f"{where}.{name}.lever_arm_m", 3)


def _check_origin(origin: Any, where: str) -> None:
    o = _object(origin, where)
    _number(o.get("lat_deg"), f"{where}.lat_deg", -89.0, 89.0)
    _number(o.get("lon_deg"), f"{where}.lon_deg", -180.0, 360.0)
    _number(o.get("h_m"), f"{where}.h_m", -1000.0, 20000.0)


def _check_nav(nav: Any, where: str) -> None:
    nav = _object(nav, where)
    for key in ("t", "lat", "lon", "h"):
        _number(nav.get(key), f"{where}.{key}")
    _vector(nav.get("v_n"), f"{where}.v_n", 3)
    C = nav.get("C_b_n")
    if not isinstance(C, list) or len(C) != 3:
        raise LogFormatError(f"{where}.C_b_n = {C!r}: expected 3 rows of 3 numbers")
    rows = np.array([_vector(r, f"{where}.C_b_n[{i}]", 3) for i, r in enumerate(C)])
    if not np.allclose(rows @ rows.T, np.eye(3), atol=1e-6):
        raise LogFormatError(f"{where}.C_b_n: not a rotation matrix (C C^T != I)")


def _check_settings(settings: Any, where: str) -> None:
    """Filter settings: numbers must be finite (their ranges are the filter's to check)."""
    for key, value in _object(settings, where).items():
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, float) and not math.isfinite(v):
                raise LogFormatError(f"{where}.{key} = {v!r}: expected a finite number")


def nav_to_dict(nav: NavState) -> NavInfo:
    """A navigation state as ``log.json``'s ``initial_nav`` (SI, radians)."""
    return {
        "t": nav.t,
        "C_b_n": np.asarray(nav.C_b_n).tolist(),
        "v_n": list(map(float, nav.v_n)),
        "lat": nav.lat,
        "lon": nav.lon,
        "h": nav.h,
    }


def nav_from_dict(d: NavInfo) -> NavState:
    """The inverse of :func:`nav_to_dict`."""
    return NavState(
        float(d["t"]),
        np.array(d["C_b_n"], dtype=float),
        np.array(d["v_n"], dtype=float),
        float(d["lat"]),
        float(d["lon"]),
        float(d["h"]),
    )
