"""The filter model of a recorded sensor log: its ``log.json`` settings, checked, with the
command line's overrides (what ``vehiclesim align LOGDIR`` runs with)."""

from __future__ import annotations

import math
from typing import get_args, get_type_hints

from align.aligner_config import AlignerConfig
from align.logs import LogFormatError, LogMetadata


def config_from_log(meta: LogMetadata, overrides: dict[str, object]) -> AlignerConfig:
    """The filter model of a log: its ``aligner_config``, the lever arms of ``log.json``
    for what it lacks, then the command line's ``overrides`` (``alignment.<field>``).
    Raises :class:`~align.logs.LogFormatError` naming a setting of the wrong kind."""
    defaults = AlignerConfig()
    names = set(AlignerConfig.__dataclass_fields__)
    given = {
        k: (tuple(v) if isinstance(v, list) else v)
        for k, v in (meta.get("aligner_config") or {}).items()
        if k in names
    }
    sensors = meta.get("sensors", {})
    if "lever_arm_m" in sensors.get("imu", {}):
        given.setdefault("r_imu_m", tuple(sensors["imu"]["lever_arm_m"]))
    if "lever_arm_m" in sensors.get("radar", {}):
        given.setdefault("r_sensor_m", tuple(sensors["radar"]["lever_arm_m"]))
    for key, value in overrides.items():
        field = key.removeprefix("alignment.")
        if field not in names:
            raise ValueError(f"override {key!r}: not an aligner setting")
        given[field] = value
    aiding = given.get("aiding", defaults.aiding)
    model = (meta.get("speed_sensor_models") or {}).get(str(aiding))
    if model is not None:  # the aiding sensor's own noise, scale factor and lever arm
        given.update(
            {k: (tuple(v) if isinstance(v, list) else v) for k, v in model.items() if k in names}
        )
    elif overrides.get("alignment.aiding") == "odometer":
        given["r_sensor_m"] = (0.0, 0.0, 0.0)  # the odometer measures at the rear axle
    for key, value in given.items():
        _check_setting(key, value, getattr(defaults, key))
    return AlignerConfig(**given)


def _check_setting(key: str, value: object, default: object) -> None:
    """A log's filter setting must have the kind of its default: a bool, one of the aiding
    names, a finite non-negative number (or null where that means off), or a tuple of
    as many finite numbers."""
    where = f"log.json: aligner_config.{key} = {value!r}"
    if value is None and key in _OPTIONAL_SETTINGS:
        return
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise LogFormatError(f"{where}: expected true or false")
    elif isinstance(default, str):
        if value not in ("radar", "odometer"):
            raise LogFormatError(f'{where}: expected "radar" or "odometer"')
    elif isinstance(default, tuple):
        if not (
            isinstance(value, tuple)
            and len(value) == len(default)
            and all(_finite(v) for v in value)
        ):
            raise LogFormatError(f"{where}: expected {len(default)} finite numbers")
    elif key in _POSITIVE_SETTINGS:
        if not (_finite(value) and float(value) > 0.0):  # type: ignore[arg-type]
            raise LogFormatError(f"{where}: expected a finite number > 0")
    elif not (_finite(value) and float(value) >= 0.0):  # type: ignore[arg-type]
        raise LogFormatError(f"{where}: expected a finite number >= 0")


_POSITIVE_SETTINGS = {
    "update_rate_hz",
    "speed_rate_hz",
    "scale_factor_tau",
    "speed_noise",
    "baro_noise",
    "max_speed",
    "max_speed_step",
    "gate_probability",
}

_OPTIONAL_SETTINGS = frozenset(
    name
    for name, hint in get_type_hints(AlignerConfig).items()
    if type(None) in get_args(hint)  # ``float | None``: null means off
)


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
