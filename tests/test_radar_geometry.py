"""The radar's beams: what each geometry reads of a known motion, which surface its
footprint lights, and what the filter does with an invalid sample."""

from __future__ import annotations

import math

import numpy as np
import pytest

from align.log_writer import LogWriter, make_metadata
from align.logs import read_sensor_log
from align.messages import SpeedSample
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.sensors.radar import VirtualRadar, forward_speed_at
from vehiclesim.sensors.radar_geometry import SURFACE_CODES, BeamGeometry
from vehiclesim.truth.truth_row import TruthRow
from vehiclesim.truth.types import WheelState

RATE = 400


def _scenario(geometry: str, **changes: object):  # type: ignore[no-untyped-def]
    sc = load_scenario("smoke")
    return with_overrides(sc, **{"sensors.radar.geometry": geometry, **changes})


def _row(t: float, v_m: tuple[float, float, float], pitch: float = 0.0) -> TruthRow:
    """A car heading north pitched nose-up by ``pitch`` (rad) whose m-frame velocity is
    v_m (m/s), no rotation rate."""
    c, s = math.cos(pitch), math.sin(pitch)
    C_m_n = np.array(((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c)))  # Rx(pitch)
    z = np.zeros(4)
    wheels = WheelState(z, z, np.zeros(4, bool), z, z, z)
    v_n = C_m_n @ np.asarray(v_m, dtype=float)
    return TruthRow(
        t, 0.6, 1.9, 400.0, v_n, C_m_n, np.zeros(3), 0.6, 1.9, 400.0, v_n, C_m_n, wheels, 0.0, False
    )


def _radar(sc, ideal: bool = True) -> VirtualRadar:  # type: ignore[no-untyped-def]
    return VirtualRadar(sc.sensors.radar, RATE, np.random.default_rng(3), ideal, sc)


def _read(radar: VirtualRadar, rows: list[TruthRow]) -> list[SpeedSample]:
    out = [radar.step(r) for r in rows]
    return [m for m in out if m is not None]


@pytest.mark.parametrize("geometry", ["single", "janus"])
def test_level_motion_reads_the_speed(geometry: str) -> None:
    radar = _radar(_scenario(geometry))
    (m,) = _read(radar, [_row(0.0, (0.0, 15.0, 0.0))])
    assert m.valid
    assert m.speed == pytest.approx(15.0, abs=1e-12)


def test_vertical_velocity_single_beam_error_janus_cancels() -> None:
    # v_z of the mounting point (bounce): the single beam reads v_y - tan(theta) v_z
    vz, theta = 0.2, math.radians(35.0)
    single = _read(_radar(_scenario("single")), [_row(0.0, (0.0, 15.0, vz))])[0]
    janus = _read(_radar(_scenario("janus")), [_row(0.0, (0.0, 15.0, vz))])[0]
    assert single.speed - 15.0 == pytest.approx(-math.tan(theta) * vz, abs=1e-12)
    assert janus.speed == pytest.approx(15.0, abs=1e-12)


def test_pitch_first_order_single_second_order_janus() -> None:
    # horizontal motion at V with the body pitched by p: the level-ground single beam
    # reads V (cos p + tan(theta) sin p), Janus V cos p (its first-order term cancels)
    V, p, theta = 15.0, math.radians(2.0), math.radians(35.0)
    v_m = (0.0, V * math.cos(p), -V * math.sin(p))  # C_m_n^T (0, V, 0)
    single = _read(_radar(_scenario("single")), [_row(0.0, v_m, p)])[0]
    janus = _read(_radar(_scenario("janus")), [_row(0.0, v_m, p)])[0]
    assert single.speed == pytest.approx(V * (math.cos(p) + math.tan(theta) * math.sin(p)))
    assert janus.speed == pytest.approx(V * math.cos(p), abs=1e-12)
    # the axis model reads v_y exactly, V cos p: like Janus
    assert forward_speed_at(_row(0.0, v_m, p), (0.0, 2.5, 0.2)) == pytest.approx(janus.speed)


def test_azimuth_lets_side_slip_in() -> None:
    sc = _scenario("single", **{"sensors.radar.azimuth_deg": 30.0})
    m = _read(_radar(sc), [_row(0.0, (0.5, 15.0, 0.0))])[0]
    # V = v_y - tan(a) v_x (a + left, v_x + right)
    assert m.speed == pytest.approx(15.0 - math.tan(math.radians(30.0)) * 0.5, abs=1e-12)


def test_footprint_ahead_of_the_mount() -> None:
    sc = _scenario("janus")
    g = BeamGeometry.from_config(sc.sensors.radar)
    reach = sc.sensors.radar.mount_height_m / math.tan(math.radians(35.0))
    assert g.footprints_m[0] == pytest.approx((0.0, reach, -0.55))
    assert g.footprints_m[1] == pytest.approx((0.0, -reach, -0.55))


def _drive(sc, seconds: float, speed: float, ideal: bool = False):  # type: ignore[no-untyped-def]
    radar = _radar(sc, ideal)
    n = round(seconds * RATE)
    rows = [_row(k / RATE, (0.0, speed, 0.0)) for k in range(n)]
    _read(radar, rows)
    return radar.samples()


def test_ice_under_the_footprint_drops_the_return() -> None:
    # the mount is 2.5 m ahead of the rear axle, the footprint 0.79 m further: an ice
    # patch from 100 to 110 m is under the beam while the rear axle is at 96.7-106.7 m
    patch = {"s_start_m": 100.0, "s_end_m": 110.0, "mu": 0.1, "surface": "ice"}
    sc = _scenario("single", **{"terrain.patches": [patch]})
    h = _drive(sc, 12.0, 10.0)
    s_axle = h["t"] * 10.0
    on_ice = h["surface"] == SURFACE_CODES.index("ice")
    assert np.array_equal(on_ice, (s_axle >= 100.0 - 3.29) & (s_axle <= 110.0 - 3.29))
    # ice 2 dB mean against a 6 dB threshold, 3 dB fading: 91 % lost in expectation
    assert h["valid"][on_ice].mean() < 0.6
    assert h["valid"][~on_ice].mean() > 0.95  # dry road: 14 dB, 0.4 % expected
    assert np.all(h["measured"][~h["valid"]] == 0.0)


def test_gravel_is_quieter_than_asphalt() -> None:
    gravel = {"s_start_m": 0.0, "s_end_m": 1e4, "mu": 0.6, "surface": "gravel"}
    # 10 s at 10 m/s: on the smoke route's first straight (it turns at 120 m)
    dry = _drive(_scenario("single"), 10.0, 10.0)
    grv = _drive(_scenario("single", **{"terrain.patches": [gravel]}), 10.0, 10.0)
    e_dry = np.std((dry["measured"] - dry["true"])[dry["valid"]])
    e_grv = np.std((grv["measured"] - grv["true"])[grv["valid"]])
    # sigma ~ 1/sqrt(SNR): 8 dB more SNR is 0.40 times the noise (fading widens both)
    assert 0.08 < e_dry < 0.14
    assert e_grv / e_dry == pytest.approx(10 ** (-8 / 20), rel=0.2)


def test_ideal_beams_keep_every_sample_and_no_noise() -> None:
    patch = {"s_start_m": 0.0, "s_end_m": 1e4, "mu": 0.1, "surface": "ice"}
    h = _drive(_scenario("janus", **{"terrain.patches": [patch]}), 2.0, 10.0, ideal=True)
    assert h["valid"].all()
    assert np.allclose(h["measured"], 10.0, atol=1e-12)


def test_radar_log_carries_the_flag_and_old_logs_read_valid(tmp_path) -> None:  # type: ignore[no-untyped-def]
    meta = make_metadata("x", 200, (0, 1.35, 0.3), 50, (0, 2.5, 0.2), 50, 10, 34.0, 108.0, 400.0)
    from align.messages import ImuSample

    with LogWriter(tmp_path / "new", meta, with_truth=False) as w:
        for k in range(10):
            w.write(ImuSample(k * 0.02, np.zeros(3), np.zeros(3)))
            w.write(SpeedSample(k * 0.02, 0.0 if k in (3, 4) else 5.0, "radar", k not in (3, 4)))
    msgs, _, _ = read_sensor_log(tmp_path / "new")
    radar = [m for m in msgs if isinstance(m, SpeedSample) and m.source == "radar"]
    assert [m.valid for m in radar] == [k not in (3, 4) for k in range(10)]
    # an old log: radar.csv without the column
    old = tmp_path / "new" / "radar.csv"
    lines = old.read_text().splitlines()
    old.write_text(
        "\n".join(["t,speed"] + [",".join(line.split(",")[:2]) for line in lines[1:]]) + "\n"
    )
    msgs, meta_back, _ = read_sensor_log(tmp_path / "new")
    radar = [m for m in msgs if isinstance(m, SpeedSample) and m.source == "radar"]
    assert len(radar) == 10 and all(m.valid for m in radar)
    assert not [i for i in meta_back["issues"] if i.file == "radar.csv"]


def test_aligner_does_not_use_an_invalid_sample() -> None:
    """An invalid sample makes the speed stale at once: the DR coasts on the SINS speed
    (not on the invalid 0 m/s, nor on the last valid speed) and the event says why."""
    from align.aligner import Aligner
    from align.aligner_config import AlignerConfig
    from align.strapdown import NavState
    from vehiclesim.truth import analytic as ft

    sc = load_scenario("smoke")
    motion = ft.VehicleMotion(forward=ft.Profile(c0=10.0))
    states = list(motion.states(3.0, sc.physics.rate_hz))
    from vehiclesim.pipeline.sources import ChassisSource, one_instant

    src = ChassisSource(sc, iter(states), None)
    from vehiclesim.sensors.suite import SensorSuite

    suite = SensorSuite(sc, 1, ideal=True)
    first = None
    al = None
    speeds_used = []
    for step in src.steps():
        row = step.row
        if first is None:
            first = row
            nav = NavState(
                row.t, row.C_b_n.copy(), row.imu_v_n.copy(), row.imu_lat, row.imu_lon, row.imu_h
            )
            al = Aligner(AlignerConfig(), nav)
        for m in one_instant(suite.step(None, row)):
            if isinstance(m, SpeedSample):
                if m.source != "radar":
                    continue
                if 1.0 <= m.t < 1.5:
                    m = SpeedSample(m.t, 0.0, "radar", False)
                al.on_speed(m)
            elif hasattr(m, "dtheta_b"):
                al.on_imu(m)
                if 1.1 <= m.t < 1.4:
                    speeds_used.append(al._speed_fresh)
            else:
                al.on_baro(m)
        if row.t >= 2.5:
            break
    assert al is not None
    assert al.faults["speed_invalid"] == 25  # 0.5 s at 50 Hz
    assert not any(speeds_used)  # stale at once, not after the 0.5 s timeout
    assert any("flagged invalid" in text for _, text in al.events)
    assert any("aiding speed back" in text for _, text in al.events)
    assert al._speed_fresh
