"""The live loop and its replays: the same messages give the same alignment.

Analytic truth (vehiclesim.truth.analytic) keeps these fast; one test drives PyBullet briefly
for the campaign path.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc

from align.logs import read_csv
from align.rotations import rotation_matrix_from_rotvec
from align.units import ARCMIN
from vehiclesim.analysis.campaign_command import run_campaign_command
from vehiclesim.output import paths as R
from vehiclesim.output.table import ALIGNMENT_COLUMNS
from vehiclesim.pipeline import align_log, run_scenario
from vehiclesim.pipeline.filter_config import initial_attitude_sigma
from vehiclesim.pipeline.session import misalignment_rad
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft

DURATION_S = 12.0


def _motion() -> ft.VehicleMotion:
    # accelerate at 1 m/s^2 while weaving (yaw rate up to ~0.06 rad/s)
    return ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(amp=0.2, freq_hz=0.05))


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    out = tmp_path_factory.mktemp("live")
    states = _motion().states(sc.duration_s, sc.physics.rate_hz)
    summary = run_scenario(sc, seed=5, out_dir=out, chassis_source=states, record=True)
    return out, summary


def _alignment(folder: Path) -> np.ndarray:
    return read_csv(folder / "alignment.csv", ALIGNMENT_COLUMNS)


def test_misalignment_convention() -> None:
    # C_est = (I - [phi x]) C_true for a small phi about each axis
    C_true = rotation_matrix_from_rotvec(np.array([0.1, -0.2, 0.3]))
    phi = np.array([2e-4, -1e-4, 3e-4])
    C_est = (
        np.eye(3) - np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
    ) @ C_true
    np.testing.assert_allclose(misalignment_rad(C_true, C_est), phi, atol=1e-7)  # 2nd order


def test_live_run_writes_every_output(live_run: tuple[Path, dict]) -> None:
    out, _summary = live_run
    for name in (
        "recording.rrd",
        "summary.json",
        "alignment.csv",
        "imu.csv",
        "radar.csv",
        "odometer.csv",
        "baro.csv",
        "truth.csv",
        "log.json",
        "truth_physics.npz",
    ):
        assert (out / name).stat().st_size > 0, name
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["scenario"] == "smoke" and on_disk["seed"] == 5
    assert on_disk["sim_time_s"] == pytest.approx(DURATION_S)
    for axis in ("east", "north", "up"):
        assert np.isfinite(on_disk["misalignment_error_arcmin"][axis])
        assert on_disk["misalignment_sigma_arcmin"][axis] > 0
    a = _alignment(out)
    # one row per filter update (10 Hz) and the error starts from the 1 deg coarse error,
    # not from zero: the first update (0.1 s, 5 radar samples while accelerating at
    # 1 m/s^2) already corrects the tilt by several arcmin (6.8' east measured)
    assert len(a) == pytest.approx(DURATION_S * 10, abs=1)
    assert np.all(np.abs(a[0, 1:4] - 60.0) < 10.0)


def test_recording_of_a_live_run_reads_back(live_run: tuple[Path, dict]) -> None:
    out, _ = live_run
    store = rrc.RrdReader(out / "recording.rrd").stream().collect()
    entity = R.misalignment_error("east")
    table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
    assert table.num_rows == len(_alignment(out))
    # the raw IMU signals at 25 Hz (every 8th of the 200 Hz samples)
    imu = store.reader(index="sim_time", contents=f"/{R.IMU_RATE}/z").to_arrow_table()
    assert imu.num_rows == pytest.approx(25 * DURATION_S, abs=2)


def test_log_replay_reproduces_the_live_alignment(
    live_run: tuple[Path, dict], tmp_path: Path
) -> None:
    out, summary = live_run
    replay = align_log(out, tmp_path / "replay", record=False)
    live, again = _alignment(out), _alignment(tmp_path / "replay")
    assert live.shape == again.shape
    # a log carries no sensor-error truth: compare everything the filter produced
    keep = [i for i, c in enumerate(ALIGNMENT_COLUMNS) if "true" not in c]
    live, again = live[:, keep], again[:, keep]
    # CSV round trip of the increments is exact (repr); only summation order may differ
    np.testing.assert_allclose(again, live, rtol=1e-9, atol=1e-9)
    assert replay["misalignment_error_arcmin"] == pytest.approx(
        summary["misalignment_error_arcmin"], abs=1e-9
    )


def test_log_replay_switches_measurements(live_run: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = live_run
    s = align_log(out, tmp_path / "nonhc", record=False, overrides={"alignment.use_nhc": False})
    assert s["flags"]["nhc"] is False
    assert not np.allclose(_alignment(tmp_path / "nonhc"), _alignment(out))


def test_a_radar_log_aligns_with_the_odometer_on_its_own_model(
    live_run: tuple[Path, dict], tmp_path: Path
) -> None:
    """--aiding odometer on a radar-aided run's log takes the odometer's noise, scale
    factor and lever arm from the log (speed_sensor_models), not the radar's: it gives the
    alignment of a live run aided by the odometer, same seed and motion."""
    out, _ = live_run
    meta = json.loads((out / "log.json").read_text())
    models = meta["speed_sensor_models"]
    assert models["radar"]["speed_noise"] != models["odometer"]["speed_noise"]
    assert models["odometer"]["r_sensor_m"] == [0.0, 0.0, 0.0]
    on_log = tmp_path / "on_log"
    align_log(out, on_log, record=False, overrides={"alignment.aiding": "odometer"})
    sc = with_overrides(
        load_scenario("smoke"), duration_s=DURATION_S, **{"alignment.aiding": "odometer"}
    )
    states = _motion().states(sc.duration_s, sc.physics.rate_hz)
    live = tmp_path / "live"
    run_scenario(sc, seed=5, out_dir=live, chassis_source=states, record=False)
    keep = [i for i, c in enumerate(ALIGNMENT_COLUMNS) if "true" not in c]
    np.testing.assert_allclose(
        _alignment(on_log)[:, keep], _alignment(live)[:, keep], rtol=1e-9, atol=1e-9
    )


def test_truth_replay_reproduces_the_live_run(live_run: tuple[Path, dict], tmp_path: Path) -> None:
    out, summary = live_run
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    again = run_scenario(
        sc, seed=5, out_dir=tmp_path / "r", record=False, truth_replay=out / "truth_physics.npz"
    )
    # the saved quaternions round-trip to ~1e-16: the errors agree far below an arcsecond
    for axis in ("east", "north", "up"):
        assert again["misalignment_error_arcmin"][axis] == pytest.approx(
            summary["misalignment_error_arcmin"][axis], abs=1e-6
        )


def test_other_seed_other_noise(live_run: tuple[Path, dict], tmp_path: Path) -> None:
    out, summary = live_run
    sc = with_overrides(load_scenario("smoke"), duration_s=DURATION_S)
    other = run_scenario(
        sc, seed=6, out_dir=tmp_path / "r", record=False, truth_replay=out / "truth_physics.npz"
    )
    assert other["misalignment_error_arcmin"] != summary["misalignment_error_arcmin"]


@pytest.mark.slow
def test_campaign_on_a_short_pybullet_drive(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario("smoke"), duration_s=6.0)
    stats = run_campaign_command([sc], [0, 1], ["full", "no-nhc"], tmp_path, progress=None)
    assert {v: s["trials"] for v, s in stats["smoke"].items()} == {"full": 2, "no-nhc": 2}
    full = stats["smoke"]["full"]
    lo, hi = full["nees_band_95"]
    assert 0 < lo < 3 < hi
    for axis in ("east", "north", "up"):
        assert full[axis]["sigma_mean_arcmin"] > 0
        assert np.isfinite(full[axis]["error_rms_arcmin"])


def _static_scenario(duration_s: float = 14.0, coarse_s: float = 6.0):
    sc = with_overrides(load_scenario("smoke"), duration_s=duration_s)
    data = sc.model_dump()
    data["speed_profile"] = [
        {"t_s": 0.0, "speed_mps": 0.0},
        {"t_s": coarse_s, "speed_mps": 0.0},
        {"t_s": duration_s, "speed_mps": 8.0},
    ]
    data["alignment"]["coarse"] = "static"
    data["alignment"]["coarse_duration_s"] = coarse_s
    from vehiclesim.scenario import parse_scenario

    return parse_scenario(data)


@pytest.mark.slow
def test_static_coarse_alignment_then_fine_alignment(tmp_path: Path) -> None:
    sc = _static_scenario()
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0))

    def states():  # at rest for the coarse period, then accelerating straight
        for s in motion.states(sc.duration_s, sc.physics.rate_hz):
            t = max(0.0, s.t - 6.0)
            moved = motion.state(t)
            yield type(s)(s.t, s.p_w, moved.v_w, moved.C_m_w, moved.omega_wm_m, moved.wheels)

    live = run_scenario(
        sc, seed=2, out_dir=tmp_path / "live", chassis_source=states(), record=False
    )
    a = _alignment(tmp_path / "live")
    assert a[0, 0] > 6.0  # the fine alignment starts after the coarse period
    # the coarse accuracy the filter is started with (level ~ accel bias / g, heading ~
    # (drift + ARW over 6 s) / (omega_ie cos L), both doubled): within 3 undoubled sigma
    sigma = np.array(initial_attitude_sigma(sc)) / 2.0 / ARCMIN
    assert np.all(np.abs(a[0, 1:4]) < 3.0 * sigma)
    assert sigma[2] < 60.0  # and that is far better than the 1 deg of the given protocol
    replay = align_log(tmp_path / "live", tmp_path / "replay", record=False)
    assert replay["misalignment_error_arcmin"] == pytest.approx(
        live["misalignment_error_arcmin"], abs=1e-9
    )


def test_static_coarse_needs_the_car_at_rest() -> None:
    from vehiclesim.scenario import ScenarioError, parse_scenario

    data = load_scenario("smoke").model_dump()
    data["alignment"]["coarse"] = "static"
    data["alignment"]["coarse_duration_s"] = 20.0  # smoke moves from t = 0
    with pytest.raises(ScenarioError, match="at rest"):
        parse_scenario(data)


def test_faulty_log_is_reported_and_survived(live_run: tuple[Path, dict], tmp_path: Path) -> None:
    # a log with a NaN row, a duplicated and an out-of-order time stamp, a 0.5 s IMU gap
    # and a radar spike still aligns; every defect is reported, nothing crashes
    import shutil

    out, summary = live_run
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    lines = (bad / "imu.csv").read_text().splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    rows[500] = rows[500].split(",")[0] + ",nan,0,0,0,0,0\n"
    rows.insert(800, rows[800])  # duplicate
    rows[900], rows[901] = rows[901], rows[900]  # out of order
    del rows[1200:1300]  # a 0.5 s gap
    (bad / "imu.csv").write_text(header + "".join(rows))
    radar = (bad / "radar.csv").read_text().splitlines(keepends=True)
    t, _, rest = radar[300].split(",", 2)
    radar[300] = f"{t},250.0,{rest}"  # a spike (the valid column kept)
    (bad / "radar.csv").write_text("".join(radar))

    s = align_log(bad, tmp_path / "out", record=False)
    kinds = " ".join(s["log_issues"])
    for kind in ("nan", "duplicate", "out_of_order", "gap"):
        assert kind in kinds, kind
    assert s["sensor_fault_kinds"].get("speed_spike", 0) >= 1
    assert s["sensor_fault_kinds"].get("imu_gap", 0) >= 1
    # the gap is bridged with its covariance grown for the unknown motion over it (0.5 s:
    # 86' of attitude sigma, then re-observed), the rest dropped: the attitude still ends
    # inside 3 sigma, and no sigma claims more than the clean replay's (measured: E -1.2'
    # against 3.0', N 0.2' against 1.8'; the clean run 1.0' and 1.5'). Before the gap
    # grew the covariance this was "within 1' of the clean run" with an overconfident sigma.
    for axis in ("east", "north", "up"):
        err, sigma = s["misalignment_error_arcmin"][axis], s["misalignment_sigma_arcmin"][axis]
        assert abs(err) < 3.0 * sigma, axis
        assert sigma >= summary["misalignment_sigma_arcmin"][axis], axis


def test_unobservable_installation_y_is_not_estimated(live_run: tuple[Path, dict]) -> None:
    _, summary = live_run
    inst = summary["installation_angle_arcmin"]
    assert abs(inst["estimate"]["y"]) < 0.01  # never updated
    assert inst["sigma"]["y"] == pytest.approx(15.0, rel=1e-3)  # stays at its prior
    assert inst["sigma"]["x"] < 15.0 and inst["sigma"]["z"] < 15.0  # x and z are estimated
