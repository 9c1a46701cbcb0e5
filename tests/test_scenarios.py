"""Scenario files: every shipped file validates; malformed input is refused with a
message that names the field and the allowed range."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

from vehiclesim.scenario import (
    SCENARIO_DIR,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
    scenario_names,
)

SHIPPED = scenario_names()
REQUIRED = {"smoke", "trajectory1", "trajectory2", "trajectory3", "wheel-slip"}


def _minimal() -> dict:
    return {
        "name": "minimal",
        "duration_s": 10.0,
        "route": {"segments": [{"length_m": 100.0}]},
        "speed_profile": [{"t_s": 0.0, "speed_mps": 0.0}, {"t_s": 5.0, "speed_mps": 5.0}],
    }


def test_required_scenarios_are_shipped() -> None:
    assert set(SHIPPED) >= REQUIRED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_and_validates(name: str) -> None:
    sc = load_scenario(name)
    assert isinstance(sc, Scenario)
    assert sc.name == name
    # The route must be long enough for the car to drive the profile to the end.
    times = [p.t_s for p in sc.speed_profile]
    speeds = [p.speed_mps for p in sc.speed_profile]
    distance = sum(
        0.5 * (v0 + v1) * (t1 - t0)
        for t0, t1, v0, v1 in zip(times, times[1:], speeds, speeds[1:], strict=False)
    )
    distance += speeds[-1] * max(0.0, sc.duration_s - times[-1])
    assert sc.route_length_m > distance
    assert all(e.t_s + e.duration_s <= sc.duration_s for e in sc.events)
    assert sc.description, "every scenario says what it is for"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_file_round_trips_through_parse(name: str) -> None:
    data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
    assert parse_scenario(data) == load_scenario(name)


def test_paper_scenarios_match_the_paper() -> None:
    for name in ("trajectory1", "trajectory2", "trajectory3"):
        sc = load_scenario(name)
        assert sc.duration_s == 600.0
        assert sc.speed_profile[0].speed_mps == 0.0
        assert math.isclose(sc.origin.lat_deg, 34.0)
    t3 = load_scenario("trajectory3")
    assert len(t3.terrain.patches) == 3
    assert len(t3.terrain.bumps) == 3
    # Sensor defaults are the paper's simulation values (DESIGN.md section 4).
    imu = t3.sensors.imu
    assert imu.gyro_bias_sigma_deg_per_h == 0.03
    assert imu.gyro_arw_deg_per_sqrt_h == 0.003
    assert imu.accel_bias_sigma_g == 1e-4
    assert imu.accel_vrw_g_per_sqrt_hz == 1e-5
    assert imu.installation_arcmin == (3.0, 10.0, 5.0)
    assert t3.sensors.radar.noise_mps == 0.1
    assert t3.sensors.radar.scale_factor_correlation_s == 300.0
    assert t3.alignment.initial_attitude_error_deg == (1.0, 1.0, 1.0)
    assert t3.alignment.initial_position_error_m == 15.0


def _set(data: dict, dotted: str, value: object) -> dict:
    out = copy.deepcopy(data)
    node = out
    *parents, leaf = dotted.split(".")
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[leaf] = value
    return out


@pytest.mark.parametrize(
    ("dotted", "value", "field", "allowed"),
    [
        ("duration_s", "long", "duration_s", "valid number"),
        ("duration_s", -1.0, "duration_s", "greater than 0"),
        ("origin", {"lat_deg": 95.0}, "origin.lat_deg", "less than or equal to 80"),
        ("physics", {"rate_hz": 50}, "physics.rate_hz", "greater than or equal to 100"),
        (
            "terrain",
            {"roughness_rms_m": 0.5},
            "terrain.roughness_rms_m",
            "less than or equal to 0.1",
        ),
        ("terrain", {"mu": 0.0}, "terrain.mu", "greater than 0"),
        (
            "route.segments.0.turn_deg",
            400.0,
            "route.segments.0.turn_deg",
            "less than or equal to 360",
        ),
        (
            "speed_profile.1.speed_mps",
            60.0,
            "speed_profile.1.speed_mps",
            "less than or equal to 40",
        ),
    ],
)
def test_out_of_range_or_wrong_type_names_field_and_range(
    dotted: str, value: object, field: str, allowed: str
) -> None:
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_set(_minimal(), dotted, value))
    msg = str(exc.value)
    assert field in msg
    assert allowed in msg


def test_unknown_field_is_refused_by_name() -> None:
    data = _minimal()
    data["terrain"] = {"roughnes_rms_m": 0.01}
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert "terrain.roughnes_rms_m" in str(exc.value)
    assert "Extra inputs are not permitted" in str(exc.value)


def test_non_increasing_speed_profile_times_are_refused() -> None:
    data = _set(_minimal(), "speed_profile.1.t_s", 0.0)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert "speed_profile" in str(exc.value)
    assert "strictly increasing" in str(exc.value)


def test_sensor_rate_must_divide_physics_rate() -> None:
    data = _minimal()
    data["physics"] = {"rate_hz": 400}
    data["sensors"] = {"radar": {"rate_hz": 30}}
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    msg = str(exc.value)
    assert "sensors.radar.rate_hz = 30" in msg
    assert "physics.rate_hz = 400" in msg


def test_event_magnitude_out_of_range_names_kind_and_range() -> None:
    data = _minimal()
    data["events"] = [{"t_s": 1.0, "duration_s": 1.0, "kind": "throttle", "magnitude": 1.5}]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    msg = str(exc.value)
    assert "events.0" in msg
    assert "throttle" in msg and "[0, 1]" in msg


def test_unknown_event_kind_is_refused() -> None:
    data = _minimal()
    data["events"] = [{"t_s": 1.0, "duration_s": 1.0, "kind": "teleport", "magnitude": 1.0}]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert "events.0.kind" in str(exc.value)
    assert "'throttle'" in str(exc.value)


def test_patch_with_reversed_bounds_is_refused() -> None:
    data = _minimal()
    data["terrain"] = {"patches": [{"s_start_m": 50.0, "s_end_m": 40.0, "mu": 0.1}]}
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert "terrain.patches.0" in str(exc.value)
    assert "s_end_m must be greater than s_start_m" in str(exc.value)


def test_unknown_scenario_name_lists_the_choices() -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario("no-such-scenario")
    assert "smoke" in str(exc.value)


def test_trajectory3_disturbances_sit_where_the_car_is_at_their_times() -> None:
    from vehiclesim.physics.speed_profile import SpeedProfile, profile_distance

    sc = load_scenario("trajectory3")
    prof = SpeedProfile.from_points(sc.speed_profile)
    slip_times = sorted({e.t_s for e in sc.events if e.kind in ("steer", "gust")})
    assert slip_times == [120.0, 270.0, 450.0]
    for t, patch in zip(
        slip_times, sorted(sc.terrain.patches, key=lambda p: p.s_start_m), strict=False
    ):
        assert 0.1 <= patch.mu <= 0.15
        # The whole event (1.5 s) on ice, with 10 m to spare before it for a lagging car.
        assert patch.s_start_m + 10.0 <= profile_distance(prof, t)
        assert profile_distance(prof, t + 1.5) <= patch.s_end_m
    jump_times = (190.0, 380.0, 540.0)
    for t, bump in zip(jump_times, sorted(sc.terrain.bumps, key=lambda b: b.s_m), strict=False):
        assert bump.s_m == pytest.approx(profile_distance(prof, t))


def test_wheel_slip_pedal_events_fire_on_low_friction() -> None:
    from vehiclesim.physics.speed_profile import SpeedProfile, profile_distance

    sc = load_scenario("wheel-slip")
    prof = SpeedProfile.from_points(sc.speed_profile)
    pedal = [e for e in sc.events if e.kind in ("throttle", "brake")]
    assert {e.kind for e in pedal} == {"throttle", "brake"}
    for e in pedal:
        s0, s1 = profile_distance(prof, e.t_s), profile_distance(prof, e.t_s + e.duration_s)
        assert any(
            p.mu <= 0.3 and p.s_start_m + 10.0 <= s0 and s1 <= p.s_end_m for p in sc.terrain.patches
        ), f"{e.kind} event at {e.t_s} s is not on a low-friction patch"


def test_faults_section_and_imu_ranges() -> None:
    from vehiclesim.pipeline.filter_config import aligner_config

    base = load_scenario("smoke")
    assert not base.faults.any  # none by default
    data = base.model_dump()
    data["sensors"]["imu"]["gyro_range_deg_per_s"] = 300.0
    data["faults"] = {
        "radar_dropouts": [{"t_s": 1.0, "duration_s": 10.0}],
        "imu_saturation": [{"t_s": 2.0, "duration_s": 0.1, "sensor": "accel"}],
    }
    sc = parse_scenario(data)
    assert sc.faults.any
    assert aligner_config(sc).gyro_range == pytest.approx(math.radians(300.0))
    for bad in (
        {"radar_dropouts": [{"t_s": 1.0, "duration_s": 0.0}]},
        {"radar_outliers": {"rate_per_s": -1.0}},
        {"imu_saturation": [{"t_s": 1.0, "duration_s": 1.0, "sensor": "mag"}]},
        {"imu_gap": []},
    ):
        data["faults"] = bad
        with pytest.raises(ScenarioError, match="faults"):
            parse_scenario(data)
