"""Scenario files: TOML -> validated, frozen pydantic models.

A scenario is everything a run depends on besides the seed: where on Earth, the
terrain, the route and speed profile, scheduled driver events, the sensors' true
error parameters and the alignment settings. Every field names its unit. Loading a
malformed file raises :class:`ScenarioError`, whose message names the field and the
allowed range (pydantic does the validation). The sensor and fault sections are in
:mod:`vehiclesim.scenario_sensors`, the shared model base in :mod:`vehiclesim.scenario_base`;
every model is importable from here.
"""

from __future__ import annotations

import itertools
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError, model_validator

from vehiclesim.scenario_base import FrozenModel, NonNegative, ScenarioError, Vec3
from vehiclesim.scenario_sensors import (
    Baro,
    FaultInterval,
    Faults,
    Imu,
    ImuSaturation,
    ImuSpikes,
    Odometer,
    Radar,
    RadarOutliers,
    Sensors,
)

__all__ = [  # the sensor and fault sections live in vehiclesim.scenario_sensors
    "SCENARIO_DIR",
    "Alignment",
    "Baro",
    "Bump",
    "ChassisControl",
    "DriverEvent",
    "DriverSettings",
    "FaultInterval",
    "Faults",
    "FrictionPatch",
    "Grade",
    "Imu",
    "ImuSaturation",
    "ImuSpikes",
    "Odometer",
    "Origin",
    "Physics",
    "Powertrain",
    "Radar",
    "RadarOutliers",
    "Route",
    "RouteSegment",
    "Rut",
    "Scenario",
    "ScenarioError",
    "Sensors",
    "SpeedPoint",
    "Terrain",
    "Vec3",
    "Vehicle",
    "Wind",
    "load_scenario",
    "parse_scenario",
    "resolve_scenario_path",
    "scenario_names",
    "with_overrides",
]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "assets" / "scenarios"


class Origin(FrozenModel):
    """Geodetic start of the route and the initial heading."""

    lat_deg: Annotated[float, Field(ge=-80, le=80)] = 34.0
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = 108.0
    h_m: Annotated[float, Field(ge=-400, le=5000)] = 400.0
    heading_deg: Annotated[float, Field(ge=0, lt=360)] = 0.0  # clockwise from north


class Physics(FrozenModel):
    rate_hz: Annotated[int, Field(ge=100, le=2000)] = 400
    settle_s: Annotated[float, Field(ge=0.5, le=10)] = 2.0  # before t = 0, not recorded


class RouteSegment(FrozenModel):
    """A piece of route of constant curvature; ``turn_deg > 0`` turns left."""

    length_m: Annotated[float, Field(gt=0, le=20000)]
    turn_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class Route(FrozenModel):
    segments: Annotated[list[RouteSegment], Field(min_length=1)]
    # Curvature steps are blended over this length (clothoid-like), so steering is smooth.
    transition_m: Annotated[float, Field(ge=0, le=200)] = 20.0


class SpeedPoint(FrozenModel):
    t_s: NonNegative
    speed_mps: Annotated[float, Field(ge=0, le=40)]


class Grade(FrozenModel):
    """Road grade along the route between two route distances (percent, + uphill)."""

    s_start_m: NonNegative
    s_end_m: NonNegative
    grade_percent: Annotated[float, Field(ge=-10, le=10)]

    @model_validator(mode="after")
    def _ordered(self) -> Grade:
        if self.s_end_m <= self.s_start_m:
            raise ValueError("s_end_m must be greater than s_start_m")
        return self


class Bump(FrozenModel):
    """A smooth cosine bump across the road at route distance ``s_m``."""

    s_m: NonNegative
    height_m: Annotated[float, Field(gt=0, le=1.0)]
    length_m: Annotated[float, Field(ge=1.0, le=50)]


class FrictionPatch(FrozenModel):
    """A stretch of road with its own friction coefficient (ice ~0.1, wet ~0.5)."""

    s_start_m: NonNegative
    s_end_m: NonNegative
    mu: Annotated[float, Field(gt=0, le=1.5)]
    surface: Literal["ice", "snow", "wet", "gravel", "dry"] = "ice"
    # Lateral extent from the route centre line, m (+ left); default: the whole road.
    lateral_min_m: float = -50.0
    lateral_max_m: float = 50.0

    @model_validator(mode="after")
    def _ordered(self) -> FrictionPatch:
        if self.s_end_m <= self.s_start_m:
            raise ValueError("s_end_m must be greater than s_start_m")
        if self.lateral_max_m <= self.lateral_min_m:
            raise ValueError("lateral_max_m must be greater than lateral_min_m")
        return self


class Rut(FrozenModel):
    """Two wheel-track troughs over a route section (vehiclesim.physics.cross_section):
    each ``depth_m`` deep and ``width_m`` wide, their centres ``spacing_m`` apart (trucks
    wear them 1.8-2.0 m apart, wider than a car's 1.55 m track)."""

    s_start_m: NonNegative
    s_end_m: NonNegative
    depth_m: Annotated[float, Field(gt=0, le=0.06)]
    width_m: Annotated[float, Field(ge=0.2, le=1.2)] = 0.6
    spacing_m: Annotated[float, Field(ge=1.0, le=2.5)] = 1.9

    @model_validator(mode="after")
    def _ordered(self) -> Rut:
        if self.s_end_m <= self.s_start_m:
            raise ValueError("s_end_m must be greater than s_start_m")
        if self.width_m > self.spacing_m:
            raise ValueError("width_m must not exceed spacing_m (the two troughs would overlap)")
        return self


class Terrain(FrozenModel):
    mu: Annotated[float, Field(gt=0, le=1.5)] = 0.9  # road friction outside patches
    # Seeded random roughness: sum of smooth waves, rms height and shortest wavelength.
    roughness_rms_m: Annotated[float, Field(ge=0, le=0.1)] = 0.01
    roughness_min_wavelength_m: Annotated[float, Field(ge=1, le=100)] = 4.0
    # Rolling hills beside the route (visual and lateral slopes), amplitude m.
    hills_amplitude_m: Annotated[float, Field(ge=0, le=50)] = 0.0
    hills_wavelength_m: Annotated[float, Field(ge=50, le=5000)] = 400.0
    cross_slope_percent: Annotated[float, Field(ge=-10, le=10)] = 0.0
    # The road falls at crown_percent to both sides of its crown line, crown_offset_m
    # left of the car's lane centre (a two-lane road: half a lane)
    crown_percent: Annotated[float, Field(ge=0, le=6)] = 0.0
    crown_offset_m: Annotated[float, Field(ge=-5, le=5)] = 1.75
    # ISO 8608 road roughness class of the two wheel tracks (vehiclesim.physics.road_profile);
    # "none": no profile (the seeded waves above are then the only roughness)
    road_class: Literal["none", "A", "B", "C", "D"] = "none"
    road_min_wavelength_m: Annotated[float, Field(ge=0.05, le=2)] = 0.1
    road_max_wavelength_m: Annotated[float, Field(ge=5, le=100)] = 100.0
    # tyre contact-patch length of the profile's enveloping filter, m (0: none)
    contact_patch_m: Annotated[float, Field(ge=0, le=0.5)] = 0.18
    grades: list[Grade] = []
    bumps: list[Bump] = []
    patches: list[FrictionPatch] = []
    ruts: Annotated[list[Rut], Field(max_length=16)] = []  # cross_section.MAX_RUTS


class Vehicle(FrozenModel):
    """The car's realism switches (vehiclesim.physics.unsprung). ``unsprung_mass_kg`` 0
    keeps the massless raycast wheels; above 0 each wheel is a mass on its tyre spring
    (a mid-size car: 35-45 kg a corner, tyre 200-300 kN/m)."""

    unsprung_mass_kg: Annotated[float, Field(ge=0, le=120)] = 0.0  # per wheel
    tyre_vertical_stiffness_n_per_m: Annotated[float, Field(ge=5e4, le=2e6)] = 2.5e5
    tyre_vertical_damping_n_s_per_m: Annotated[float, Field(ge=0, le=5000)] = 150.0
    # Pedal actuators: throttle (drive-by-wire) and brake pressure build-up and release,
    # full range per second; 0: the pedals act at once (no limit)
    throttle_rate_per_s: Annotated[float, Field(ge=0, le=1000)] = 0.0
    brake_rate_per_s: Annotated[float, Field(ge=0, le=1000)] = 0.0
    # Jounce bumper (VehicleParams when unset): travel from static to its first touch,
    # its rate there and its progression length d_p (F = k d (1 + (d / d_p)^2))
    bump_travel_m: Annotated[float, Field(ge=0.02, le=0.2)] | None = None
    bump_stop_rate_n_per_m: Annotated[float, Field(ge=1e4, le=5e6)] | None = None
    bump_stop_progression_m: Annotated[float, Field(ge=0.005, le=0.1)] | None = None


class ChassisControl(FrozenModel):
    """Anti-lock brakes and traction control (vehiclesim.physics.brake_control).
    ``traction_control``: "driver" the driver's throttle fade on the driven wheels' slip,
    "system" a production traction control (engine torque cut and brake on a spinning
    wheel, against the undriven wheels' speed), "off" none."""

    abs: bool = False
    traction_control: Literal["driver", "system", "off"] = "driver"
    # ABS: the rim deceleration beyond the car's (m/s^2) and the slip that start a
    # pressure release, on a surface of friction 1 (both scale with the friction the car
    # uses, vehiclesim.physics.brake_control)
    abs_decel_threshold_mps2: Annotated[float, Field(ge=5, le=300)] = 30.0
    abs_slip_threshold: Annotated[float, Field(ge=0.02, le=0.5)] = 0.15
    # TC: target slip of the driven wheels and the speed margin added to it
    tc_target_slip: Annotated[float, Field(ge=0.01, le=0.3)] = 0.03
    tc_margin_mps: Annotated[float, Field(ge=0, le=3)] = 0.3


class Powertrain(FrozenModel):
    """Engine, clutch, 6-speed gearbox and engine mounts (vehiclesim.physics.powertrain).
    ``enabled`` false keeps the drive torque map of the massless car (no gears, no engine
    vibration)."""

    enabled: bool = False
    idle_rpm: Annotated[float, Field(ge=500, le=1500)] = 800.0
    torque_lag_s: Annotated[float, Field(gt=0, le=2)] = 0.12  # first-order torque lag
    shift_time_s: Annotated[float, Field(ge=0.05, le=2)] = 0.4  # torque interruption
    # engine-on-mounts modes (vertical bounce, roll about the crankshaft), Hz, and the
    # mounts' loss factor (rubber 0.1-0.3)
    mount_vertical_hz: Annotated[float, Field(ge=3, le=40)] = 10.0
    mount_roll_hz: Annotated[float, Field(ge=3, le=40)] = 12.0
    mount_loss_factor: Annotated[float, Field(ge=0.01, le=1)] = 0.2


DriverEventKind = Literal["throttle", "brake", "steer", "gust"]


class DriverEvent(FrozenModel):
    """A scheduled disturbance. ``magnitude``: throttle and brake as a fraction of the
    maximum torque (0..1), steer in degrees of road-wheel angle added, gust as a
    lateral force on the chassis in newtons (+ to the right of the car)."""

    t_s: NonNegative
    duration_s: Annotated[float, Field(gt=0, le=60)]
    kind: DriverEventKind
    magnitude: float

    @model_validator(mode="after")
    def _magnitude_range(self) -> DriverEvent:
        limits = {"throttle": (0, 1), "brake": (0, 1), "steer": (-35, 35), "gust": (-2e4, 2e4)}
        lo, hi = limits[self.kind]
        if not lo <= self.magnitude <= hi:
            raise ValueError(f"magnitude for a {self.kind} event must be in [{lo}, {hi}]")
        return self


class DriverSettings(FrozenModel):
    """Who drives (vehiclesim.physics.human_driver). ``model``: "ideal" the controller
    alone (it tracks the centre line and the speed profile exactly); "human" the same
    controller seen through a person: the state perceived ``reaction_time_s`` late, speed
    misjudged, the aimed lane position wandering, steering through the arms' lag with
    motor noise, pedal noise. ``preset`` gives every value; a field set here replaces the
    preset's. Random parts drawn from ``seed`` (None: the scenario's seed)."""

    model: Literal["ideal", "human"] = "ideal"
    preset: Literal["calm", "nervous"] = "calm"
    seed: Annotated[int, Field(ge=0)] | None = None
    reaction_time_s: Annotated[float, Field(ge=0, le=1.5)] | None = None
    neuromuscular_lag_s: Annotated[float, Field(ge=0, le=1)] | None = None
    preview_time_s: Annotated[float, Field(ge=0.3, le=5)] | None = None  # path look-ahead
    steer_noise_deg: Annotated[float, Field(ge=0, le=5)] | None = None  # road-wheel angle
    steer_noise_correlation_s: Annotated[float, Field(gt=0, le=10)] | None = None
    wander_m: Annotated[float, Field(ge=0, le=2)] | None = None  # aimed lane position, std
    wander_correlation_s: Annotated[float, Field(gt=0, le=120)] | None = None
    lane_half_width_m: Annotated[float, Field(gt=0, le=3)] | None = None
    speed_gain: Annotated[float, Field(gt=0, le=5)] | None = None  # (m/s^2) per (m/s)
    speed_noise_mps: Annotated[float, Field(ge=0, le=5)] | None = None  # misjudged speed
    speed_noise_correlation_s: Annotated[float, Field(gt=0, le=60)] | None = None
    pedal_noise: Annotated[float, Field(ge=0, le=0.5)] | None = None  # pedal fraction, std
    pedal_noise_correlation_s: Annotated[float, Field(gt=0, le=10)] | None = None


class Wind(FrozenModel):
    """Wind on the car (vehiclesim.physics.wind): a mean wind and Dryden turbulence of its
    lateral component, a frozen field the car drives through, pushing the chassis
    sideways with ``0.5 rho A C_y_beta V_air w_lateral``. All zero by default."""

    mean_speed_mps: Annotated[float, Field(ge=0, le=40)] = 0.0
    from_deg: Annotated[float, Field(ge=0, lt=360)] = 270.0  # blowing from, cw from north
    turbulence_sigma_mps: Annotated[float, Field(ge=0, le=10)] = 0.0  # lateral, std
    # Dryden length scale of the lateral component (MIL-F-8785C low altitude at 3 m: 23 m)
    turbulence_length_m: Annotated[float, Field(ge=1, le=1000)] = 23.0
    frontal_area_m2: Annotated[float, Field(gt=0, le=10)] = 2.2
    side_force_per_rad: Annotated[float, Field(ge=0, le=10)] = 2.5  # C_y_beta on that area
    air_density_kg_m3: Annotated[float, Field(gt=0, le=2)] = 1.2
    seed: Annotated[int, Field(ge=0)] | None = None  # None: the scenario's seed

    @property
    def any(self) -> bool:
        return self.mean_speed_mps > 0.0 or self.turbulence_sigma_mps > 0.0


class Alignment(FrozenModel):
    """Coarse then fine alignment. ``coarse = "given"`` starts the SINS from the truth
    rotated by ``initial_attitude_error_deg`` (the paper's protocol); ``"static"`` runs
    the analytic coarse alignment on the first ``coarse_duration_s`` of IMU data, during
    which the speed profile must keep the car at rest."""

    coarse: Literal["given", "static"] = "given"
    coarse_duration_s: Annotated[float, Field(ge=1, le=600)] = 30.0
    initial_attitude_error_deg: Vec3 = (1.0, 1.0, 1.0)  # about E, N, U
    initial_position_error_m: NonNegative = 15.0
    aiding: Literal["radar", "odometer"] = "radar"
    use_attitude_difference: bool = True
    use_velocity_difference: bool = True
    use_nhc: bool = True
    use_baro: bool = True
    gate_probability: Annotated[float, Field(gt=0.5, lt=1)] = 0.9999
    gating: bool = True  # false: no innovation gating (what the gate buys, in campaigns)
    # the friction coefficient the constraint's turn-slip model assumes (the tyres need more
    # slip angle than in proportion near it, align.constraint.tyre_slip_factor); 0: linear
    road_friction: Annotated[float, Field(ge=0, le=1.5)] = 0.9
    # updates over which the constraint's residual correlation sets its variance factor
    # (align.constraint_guard.correlation_factor); 0: every update independent
    constraint_correlation_updates: Annotated[int, Field(ge=0, le=600)] = 20
    update_rate_hz: Annotated[float, Field(gt=0, le=200)] = 10.0


class Scenario(FrozenModel):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    duration_s: Annotated[float, Field(gt=0, le=7200)]
    seed: Annotated[int, Field(ge=0)] = 0
    origin: Origin = Origin()
    physics: Physics = Physics()
    route: Route
    speed_profile: Annotated[list[SpeedPoint], Field(min_length=1)]
    terrain: Terrain = Terrain()
    vehicle: Vehicle = Vehicle()
    chassis_control: ChassisControl = ChassisControl()
    powertrain: Powertrain = Powertrain()
    events: list[DriverEvent] = []
    driver: DriverSettings = DriverSettings()
    wind: Wind = Wind()
    sensors: Sensors = Sensors()
    alignment: Alignment = Alignment()
    faults: Faults = Faults()

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        times = [p.t_s for p in self.speed_profile]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError("speed_profile: t_s must be strictly increasing")
        a = self.alignment
        if a.coarse == "static":
            if a.coarse_duration_s >= self.duration_s:
                raise ValueError("alignment.coarse_duration_s must be shorter than duration_s")
            moving = [
                p for p in self.speed_profile if p.t_s <= a.coarse_duration_s and p.speed_mps > 0.0
            ]
            nxt = [p for p in self.speed_profile if p.t_s > a.coarse_duration_s]
            if moving or not nxt or (self.speed_profile[0].t_s > 0.0):
                raise ValueError(
                    "alignment.coarse = 'static' needs the car at rest: speed_profile must "
                    f"be 0 m/s from t = 0 to coarse_duration_s = {a.coarse_duration_s} s"
                )
        rate = self.physics.rate_hz
        for name in ("imu", "radar", "odometer", "baro"):
            r = getattr(self.sensors, name).rate_hz
            if rate % r:
                raise ValueError(
                    f"sensors.{name}.rate_hz = {r} must divide physics.rate_hz = {rate}"
                )
        return self

    @property
    def route_length_m(self) -> float:
        return sum(s.length_m for s in self.route.segments)


def _format_error(err: ValidationError, source: str) -> str:
    lines = [f"invalid scenario {source}:"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        lines.append(f"  {loc}: {e['msg']} (got {e.get('input')!r})")
    return "\n".join(lines)


def parse_scenario(data: dict, source: str = "<dict>") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_error(err, source)) from None


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"scenario file not found: {p}")
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        raise ScenarioError(
            f"unknown scenario {name_or_path!r}; choose one of {', '.join(scenario_names())} "
            "or give a path to a .toml file"
        )
    return candidate


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by name (``assets/scenarios/NAME.toml``) or path."""
    path = resolve_scenario_path(name_or_path)
    if path.is_dir():
        raise ScenarioError(f"invalid scenario {path}: a folder, expected a .toml file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"invalid scenario {path}: not a text file (byte {err.start} is "
            "not UTF-8); expected TOML"
        ) from None
    except OSError as err:
        raise ScenarioError(f"invalid scenario {path}: cannot read it ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"invalid scenario {path}: not valid TOML: {err}") from None
    return parse_scenario(data, str(path))


def with_overrides(scenario: Scenario, **changes: object) -> Scenario:
    """A copy with dotted-path changes, re-validated: ``{"alignment.use_nhc": False}``."""
    data = scenario.model_dump()
    for dotted, value in changes.items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node[key]
        node[leaf] = value
    return parse_scenario(data, f"{scenario.name} (overridden)")
