"""The realistic car of issue 11: ISO 8608 road, unsprung wheels, anti-lock brakes and
traction control; and that none of it is on by default."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from vehiclesim.physics.brake_control import ControlSettings, control_step, initial_state
from vehiclesim.physics.road_profile import (
    GRAIN_N,
    HOP_N,
    ISO_8608_GD_N0,
    SAMPLE_M,
    RoadProfile,
    bessel_k1,
    isotropic_coherence,
    profile_height,
)
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.physics.unsprung import corner_table, sprung_body
from vehiclesim.physics.vehicle import VehicleParams, static_loads
from vehiclesim.scenario import ScenarioError, load_scenario, parse_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[1]
P = VehicleParams()


def _welch(x: np.ndarray, nseg: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    win = np.hanning(nseg)
    segs = [x[i : i + nseg] for i in range(0, len(x) - nseg + 1, nseg // 2)]
    p = np.mean([np.abs(np.fft.rfft(win * s)) ** 2 for s in segs], axis=0)
    p *= 2.0 * SAMPLE_M / (win @ win)
    return np.fft.rfftfreq(nseg, SAMPLE_M), p


# --------------------------------------------------------------------------- road


def test_bessel_k1_against_scipy() -> None:
    special = pytest.importorskip("scipy.special")
    x = np.geomspace(1e-3, 40.0, 300)
    np.testing.assert_allclose(bessel_k1(x), special.k1(x), rtol=2e-7)


@pytest.mark.parametrize("road_class", ["A", "C"])
def test_profile_has_the_iso_8608_spectrum(road_class: str) -> None:
    """10 km of one track: the Welch PSD over 0.05-5 cycle/m against G_d(n0) (n/n0)^-2.
    Each band average is over about 30 frequency bins of 48 segments: its spread is a few
    percent, so 15 % is the tolerance (the window smears the lowest band a little)."""
    rp = RoadProfile(road_class, 7, 1.55, patch_m=0.0)
    z = rp.track_samples(0, 400_000)[:, 0]
    f, p = _welch(z)
    f, p = f[1:], p[1:]
    model = ISO_8608_GD_N0[road_class] * (f / 0.1) ** -2.0
    for lo, hi in ((0.05, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 5.0)):
        band = (f >= lo) & (f < hi)
        ratio = np.mean(p[band] / model[band])
        assert abs(ratio - 1.0) < 0.15, (lo, hi, ratio)


def test_contact_patch_filters_short_wavelengths() -> None:
    """The moving average over a 0.18 m patch: |sinc(n a)|^2 of the unfiltered PSD (at
    4 cycle/m: 0.23; at 1 cycle/m: 0.90)."""
    raw = RoadProfile("B", 3, 1.55, patch_m=0.0).track_samples(0, 200_000)[:, 0]
    flt = RoadProfile("B", 3, 1.55, patch_m=0.18).track_samples(0, 200_000)[:, 0]
    f, p0 = _welch(raw)
    _, p1 = _welch(flt)
    for n in (1.0, 4.0):
        band = (f > 0.9 * n) & (f < 1.1 * n)
        # the same random amplitudes, so the ratio per bin is the filter (5 %: leakage)
        assert np.mean(p1[band] / p0[band]) == pytest.approx(
            np.mean(np.sinc(f[band] * 0.18) ** 2), rel=0.05
        )


def test_left_right_coherence_is_isotropic() -> None:
    """Squared coherence of the two tracks against (x K1(x))^2: within 0.1 where it is
    large (estimator bias and spread of 48 segments)."""
    z = RoadProfile("B", 11, 1.55, patch_m=0.0).track_samples(0, 400_000)
    f, pl = _welch(z[:, 0])
    _, pr = _welch(z[:, 1])
    nseg = 8192
    win = np.hanning(nseg)
    segs = range(0, len(z) - nseg + 1, nseg // 2)
    cross = np.mean(
        [
            np.fft.rfft(win * z[i : i + nseg, 0]) * np.conj(np.fft.rfft(win * z[i : i + nseg, 1]))
            for i in segs
        ],
        axis=0,
    )
    cross *= 2.0 * SAMPLE_M / (win @ win)
    coh2 = np.abs(cross) ** 2 / (pl * pr)
    for n in (0.03, 0.06, 0.1):
        band = (f > 0.9 * n) & (f < 1.1 * n)
        expected = np.mean(isotropic_coherence(f[band], 1.55) ** 2)
        assert np.mean(coh2[band]) == pytest.approx(expected, abs=0.1)


def test_profile_is_deterministic_and_seamless() -> None:
    """The road at a distance is the same whatever was made before; across a grain
    boundary the slope and curvature are as smooth as anywhere (the Vorbis window)."""
    a = RoadProfile("C", 5, 1.55)
    b = RoadProfile("C", 5, 1.55)
    far = a.track_samples(50_000, 3000)
    b.track_samples(0, 10_000)  # b makes other grains first
    np.testing.assert_array_equal(b.track_samples(50_000, 3000), far)
    z = a.track_samples(0, 40 * HOP_N)[:, 0]
    curv = np.abs(np.diff(z, 2))
    edges = np.arange(1, 39) * HOP_N
    at_edges = np.max([curv[e - 3 : e + 3].max() for e in edges])
    assert at_edges < 4.0 * np.percentile(curv, 99)


def test_window_kernel_equals_numpy_evaluation() -> None:
    """The compiled per-ray profile and RoadProfile.eval agree (to rounding), on and
    beside the tracks; outside the window the kernel says so."""
    rp = RoadProfile("B", 9, 1.55)
    rp.window(100.0, 150.0)
    rng = np.random.default_rng(1)
    s = rng.uniform(rp.window_lo_m, rp.window_hi_m, 200)
    lat = rng.uniform(-3.0, 3.0, 200)
    z, zs, zl = rp.eval(s, lat)
    for j in range(200):
        ok, zk, zsk, zlk = profile_height(rp.meta, rp.samples, s[j], lat[j])
        assert ok
        assert (zk, zsk, zlk) == pytest.approx((z[j], zs[j], zl[j]), abs=1e-12)
    assert not profile_height(rp.meta, rp.samples, rp.window_lo_m - 100.0, 0.0)[0]
    assert rp.samples.shape == (8192, 2) and GRAIN_N == 2 * HOP_N


def test_profile_tracks_at_the_wheels() -> None:
    """At l = +b/2 the surface is the left track, at -b/2 the right one."""
    rp = RoadProfile("B", 2, 1.55)
    s = np.linspace(10.0, 20.0, 50)
    left, _, _ = rp.eval(s, np.full(50, 0.775))
    right, _, _ = rp.eval(s, np.full(50, -0.775))
    i = np.round(s / SAMPLE_M).astype(int)
    tracks = rp.track_samples(0, int(i.max()) + 2)
    on_grid = np.isclose(s / SAMPLE_M, i)
    np.testing.assert_allclose(left[on_grid], tracks[i[on_grid], 0], atol=1e-15)
    np.testing.assert_allclose(right[on_grid], tracks[i[on_grid], 1], atol=1e-15)


# --------------------------------------------------------------------------- defaults


@pytest.mark.parametrize("name", ["trajectory1", "trajectory2", "trajectory3"])
def test_paper_trajectories_drive_the_real_car(name: str) -> None:
    """The paper's trajectories run on the real car: unsprung wheels, an ISO 8608 road, the
    engine, anti-lock brakes and the traction control (none of the idealised car's roads)."""
    sc = load_scenario(name)
    assert sc.terrain.road_class == "B" and sc.terrain.roughness_rms_m == 0.0
    assert sc.vehicle.unsprung_mass_kg > 0 and sc.powertrain.enabled
    assert sc.chassis_control.abs and sc.chassis_control.traction_control == "system"
    sim = PhysicsSim(sc)
    try:
        assert sim.ext is not None and sim.terrain.profile is not None
    finally:
        sim.close()


def test_scenarios_that_ask_for_nothing_keep_the_massless_car() -> None:
    """A scenario that leaves the realism sections out gets the earlier step."""
    sc = load_scenario("wheel-slip")
    assert sc.terrain.road_class == "none"
    sim = PhysicsSim(sc)
    try:
        assert sim.ext is None and sim.terrain.profile is None
    finally:
        sim.close()


def test_new_fields_name_themselves_when_out_of_range() -> None:
    base = load_scenario("smoke").model_dump()
    for section, field, bad in (
        ("vehicle", "unsprung_mass_kg", -1.0),
        ("vehicle", "tyre_vertical_stiffness_n_per_m", 1.0),
        ("chassis_control", "traction_control", "maybe"),
        ("terrain", "road_class", "E"),
        ("terrain", "road_min_wavelength_m", 0.0),
    ):
        data = {**base, section: {**base[section], field: bad}}
        with pytest.raises(ScenarioError, match=f"{section}.{field}"):
            parse_scenario(data)


# --------------------------------------------------------------------------- unsprung


def test_sprung_body_and_corners_add_up_to_the_car() -> None:
    """Sprung mass + 4 wheels = the car; the static tyre loads carry the whole car; the
    wheel-hop frequency sqrt((k + k_t) / m_u) / 2 pi of the default corners is 10-15 Hz
    (Gillespie, Fundamentals of Vehicle Dynamics, 1992: wheel hop 10-12 Hz; a mid-size
    car's 35-45 kg corner on a 200-300 kN/m tyre)."""
    tab = corner_table(P, 40.0, 2.5e5, 150.0)
    m_s, com_s, inertia = sprung_body(P, tab)
    assert m_s == pytest.approx(P.mass - 160.0)
    centres = P.hardpoints_m.copy()
    centres[:, 2] -= tab["static_length"]
    np.testing.assert_allclose(m_s * com_s + 40.0 * centres.sum(axis=0), P.mass * P.com_m)
    assert np.all(inertia > 0.0) and np.all(inertia < np.asarray(P.inertia_m))
    loads = np.array(static_loads(P))
    strut = (tab["free_length"] - tab["static_length"]) * np.array(
        [P.spring_front] * 2 + [P.spring_rear] * 2
    )
    np.testing.assert_allclose(strut + 40.0 * 9.80665, loads)  # strut + wheel weight
    k = np.array([P.spring_front, P.spring_rear])
    hop = np.sqrt((k + 2.5e5) / 40.0) / (2.0 * math.pi)
    assert np.all((hop > 10.0) & (hop < 15.0))


def test_unsprung_car_stands_level_on_its_tyres() -> None:
    """PyBullet: after settling, the tyre loads sum to the whole car's weight (0.5 %:
    the settle's last motion) and the chassis stands still to mm/s."""
    sc = with_overrides(
        load_scenario("smoke"),
        **{"vehicle.unsprung_mass_kg": 40.0, "terrain.roughness_rms_m": 0.0},
    )
    sim = PhysicsSim(sc)
    try:
        st = sim.settle()
        assert sim.ext is not None
        assert sim.wheel_state.load.sum() == pytest.approx(P.mass * sim.world.g, rel=5e-3)
        assert np.linalg.norm(st.v_w) < 5e-3
        assert sim.world.urdf_mass == pytest.approx(P.mass - 160.0)
    finally:
        sim.close()


# --------------------------------------------------------------------------- control


def test_abs_releases_a_locking_wheel_and_tc_cuts_a_spinning_one() -> None:
    """Controller alone: a front wheel slowing at 100 m/s^2 with the car at 20 m/s gets
    its pressure released; driven wheels 30 % faster than the front cut the throttle;
    wheels in the air hold a low pressure and no drive."""
    cfg = ControlSettings(abs_on=True, tc_on=True).record()
    st = initial_state()
    r = P.wheel_radius
    dt = 1.0 / 400.0
    full = np.array([2000.0, 2000.0, 1200.0, 1200.0])
    out = np.zeros(4)
    contact = np.ones(4)
    w = np.full(4, 20.0 / r)
    for _ in range(40):  # steady braking first
        control_step(cfg[()], st[()], 0.0, 1.0, w, contact, -8.0, dt, full, out)
        w = w - 8.0 / r * dt
    p_before = float(st["pressure"][0])
    for _ in range(12):  # wheel 0 locks up
        w[1:] -= 8.0 / r * dt
        w[0] -= 100.0 / r * dt
        control_step(cfg[()], st[()], 0.0, 1.0, w, contact, -8.0, dt, full, out)
    assert float(st["phase"][0]) == 1.0  # RELEASE
    assert out[0] < p_before * full[0]
    st = initial_state()
    w = np.array([10.0, 10.0, 13.0, 13.0]) / r
    thr = 1.0
    for _ in range(100):
        thr = control_step(cfg[()], st[()], 1.0, 0.0, w, contact, 0.0, dt, full, out)
    assert thr < 0.2
    thr = control_step(cfg[()], st[()], 1.0, 0.0, w, np.zeros(4), 0.0, dt, full, out)
    assert thr == 0.0


def _car_realism():  # type: ignore[no-untyped-def]
    """scripts/car_realism.py as a module (its scenarios and drive loop)."""
    spec = importlib.util.spec_from_file_location(
        "car_realism", ROOT / "scripts" / "car_realism.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stop(mu: float, v0: float, abs_on: bool) -> dict[str, float]:
    mod = _car_realism()
    sc = mod.scenario(
        "abs",
        24.0,
        [(0.0, 0.0), (18.0, v0)],
        {"mu": 0.9, "roughness_rms_m": 0.0, "patches": mod._ice(mu, v0)},
        {
            "vehicle": {"unsprung_mass_kg": 40.0, "brake_rate_per_s": 8.0},
            "chassis_control": {"abs": abs_on},
        },
        [{"t_s": 20.0, "duration_s": 4.0, "kind": "brake", "magnitude": 1.0}],
    )
    d = mod.drive(sc)
    on = (d["t"] > 20.4) & (d["v"] > 1.5)  # the ABS leaves the brakes to the pedal below
    a = -np.polyfit(d["t"][on], d["v"][on], 1)[0]
    return {
        "decel_mu_g": a / (mu * 9.80665),
        "locked": float(np.mean(d["slip"][on] < -0.9)),
        "cycles_hz": mod._cycles_per_s(d["phase"][on], d["t"][on]) if abs_on else 0.0,
    }


@pytest.mark.slow
def test_abs_stop_on_dry_road_keeps_the_wheels_turning() -> None:
    """Floored brake from 20 m/s on mu 0.9: without ABS the wheels lock (most of the
    stop); with it no wheel is locked more than 5 % of the time and the deceleration is
    at least 0.8 mu g (the locked car's sliding friction gives about 0.85)."""
    off = _stop(0.9, 20.0, False)
    on = _stop(0.9, 20.0, True)
    assert off["locked"] > 0.5
    assert on["locked"] < 0.05
    assert on["decel_mu_g"] > off["decel_mu_g"] + 0.05  # the tyre's peak, not its slide
    assert 2.0 < on["cycles_hz"] < 6.0  # production cycling, a few per second


@pytest.mark.slow
def test_abs_stop_on_ice_beats_locked_wheels() -> None:
    """Floored brake from 12 m/s on mu 0.1 (the tyre peaks at 1.3 % slip there): the
    anti-lock car stops at least as hard as the locked one (its sliding friction, 0.83
    mu g measured) and cycles at a few hertz, where thresholds fixed for dry asphalt
    released early and cycled at 13 Hz."""
    off = _stop(0.1, 12.0, False)
    on = _stop(0.1, 12.0, True)
    assert on["locked"] < 0.05
    assert on["decel_mu_g"] >= off["decel_mu_g"]
    assert 2.0 < on["cycles_hz"] < 6.0


@pytest.mark.slow
def test_abs_keeps_the_car_steerable_while_stopping() -> None:
    """Locked front wheels do not steer (no yaw from the steer); under ABS the car turns
    with more than half the yaw rate it has unbraked (measured 9.5 against 15.0 deg/s)."""
    peak = _car_realism().peak_yaw_rate_after_steer
    free = peak(0.9, 20.0, abs_on=False, brake=False)
    locked = peak(0.9, 20.0, abs_on=False, brake=True)
    abs_on = peak(0.9, 20.0, abs_on=True, brake=True)
    assert free > math.radians(10.0)
    assert locked < 0.1 * free
    assert abs_on > 0.5 * free
