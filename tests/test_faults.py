"""Sensor faults injected from the scenario's [faults] section: each is detected and
survived with the covariance telling the truth.

Short analytic drives (vehiclesim.truth.analytic, physics 200 Hz, IMU 100 Hz) with a
weaving, speed-varying motion. The bound every fault must meet: the final misalignment
error inside 3 sigma on every axis, and no sigma smaller than the same run's without the
fault (a fault removes information, it never adds it), to 1 %: the sigma depends a little
on the estimated trajectory, where H is evaluated, which a fault moves.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from align.aligner import ImuGapError
from align.messages import ImuSample, SpeedSample
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, parse_scenario, with_overrides
from vehiclesim.sensors.faults import FaultInjector, offset_speed, saturate
from vehiclesim.truth import analytic as ft

sys.path.insert(0, str(Path(__file__).parent))  # test_aligner's drive, for aligner-level tests
AXES = ("east", "north", "up")


def _scenario(duration_s: float, faults: dict[str, Any] | None = None):  # type: ignore[no-untyped-def]
    sc = with_overrides(
        load_scenario("smoke"),
        duration_s=duration_s,
        **{"physics.rate_hz": 200, "sensors.imu.rate_hz": 100},
    )
    if faults:
        data = sc.model_dump()
        data["faults"] = faults
        sc = parse_scenario(data)
    return sc


def _run(tmp: Path, duration_s: float, faults: dict[str, Any] | None = None) -> dict:
    sc = _scenario(duration_s, faults)
    motion = ft.VehicleMotion(
        forward=ft.Profile(c0=10.0, amp=2.0, freq_hz=0.05), yaw=ft.Profile(amp=0.2, freq_hz=0.05)
    )
    return run_scenario(
        sc,
        seed=5,
        out_dir=tmp,
        record=False,
        save_physics_truth=False,
        chassis_source=motion.states(duration_s, sc.physics.rate_hz),
    )


_clean: dict[float, dict] = {}


def _clean_run(tmp_path_factory: pytest.TempPathFactory, duration_s: float) -> dict:
    if duration_s not in _clean:
        _clean[duration_s] = _run(tmp_path_factory.mktemp("clean"), duration_s)
    return _clean[duration_s]


def _assert_honest(s: dict, clean: dict) -> None:
    err, sig = s["misalignment_error_arcmin"], s["misalignment_sigma_arcmin"]
    for a in AXES:
        assert np.isfinite(err[a]) and abs(err[a]) < 3.0 * sig[a], (a, err[a], sig[a])
        assert sig[a] >= clean["misalignment_sigma_arcmin"][a] * 0.99, a


@pytest.mark.parametrize("duration_s", [10.0, 60.0])
def test_radar_dropout(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory, duration_s: float
) -> None:
    # no radar from t = 5 s for 10 s (60 s): the DR is held, the velocity difference waits;
    # 10 s of fresh radar after it
    total = 5.0 + duration_s + 10.0
    s = _run(tmp_path, total, {"radar_dropouts": [{"t_s": 5.0, "duration_s": duration_s}]})
    assert s["sensor_fault_kinds"].get("speed_dropout") == 1
    assert "speed_spike" not in s["sensor_fault_kinds"]  # the first fresh speed is taken
    _assert_honest(s, _clean_run(tmp_path_factory, total))


def test_radar_outliers(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    # 2 m/s (20 sigma, under the 3 m/s spike test) at 1 per second and on three filter
    # update instants (an outlier reaches the filter only when it is the latest sample at
    # an update): the velocity difference's chi-square gate rejects them
    faults = {
        "radar_outliers": {"rate_per_s": 1.0, "times_s": [8.0, 10.0, 12.0], "magnitude_mps": 2.0}
    }
    s = _run(tmp_path, 20.0, faults)
    assert s["rejected_updates"]["velocity"] >= 3
    _assert_honest(s, _clean_run(tmp_path_factory, 20.0))


def test_imu_spike(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    # 0.5 rad in one 10 ms increment (50 rad/s, beyond the 400 deg/s range) at t = 8 s and
    # 1e300 (absurd) at t = 12 s: both rejected and bridged
    s = _run(tmp_path, 20.0, {"imu_spikes": {"times_s": [8.0, 12.0], "gyro_rad": 0.5}})
    assert s["sensor_fault_kinds"].get("imu_range") == 2
    _assert_honest(s, _clean_run(tmp_path_factory, 20.0))


def test_absurd_imu_value_is_rejected() -> None:
    # one finite but absurd sample (1e300) used to turn the navigation into NaN: now it is
    # rejected as outside the range and the next sample bridges it (aligner level: the
    # session's health metrics, align/health.py, overflow on it before the aligner runs)
    import test_aligner as ta

    def tamper(k: int, msgs: list) -> list:
        if k == 500:
            return [
                ImuSample(m.t, m.dtheta_b + 1e300, m.dv_b) if isinstance(m, ImuSample) else m
                for m in msgs
            ]
        return msgs

    al, _ = ta._run(10.0, ta.AlignerConfig(), tamper)
    assert al.faults == {"imu_range": 1}
    assert np.all(np.isfinite(al.nav.C_b_n)) and np.all(np.isfinite(al.P))
    clean, _ = ta._run(10.0, ta.AlignerConfig())
    assert np.all(al.estimate().phi_sigma >= 0.99 * clean.estimate().phi_sigma)


def test_imu_saturation(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    # the gyros read their range for 0.2 s: 20 samples rejected, bridged as a 0.2 s gap
    s = _run(tmp_path, 20.0, {"imu_saturation": [{"t_s": 8.0, "duration_s": 0.2}]})
    assert s["sensor_fault_kinds"].get("imu_range") == 20
    assert "imu_gap" not in s["sensor_fault_kinds"]  # the rejected samples, not a gap
    _assert_honest(s, _clean_run(tmp_path_factory, 20.0))


def test_imu_gap_bridged(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    s = _run(tmp_path, 20.0, {"imu_gaps": [{"t_s": 8.0, "duration_s": 0.5}]})
    assert s["sensor_fault_kinds"].get("imu_gap") == 1
    _assert_honest(s, _clean_run(tmp_path_factory, 20.0))


def test_imu_gap_too_long_stops(tmp_path: Path) -> None:
    with pytest.raises(ImuGapError, match=r"IMU gap of 2\.000 s from t = 7\.99\d s"):
        _run(tmp_path, 15.0, {"imu_gaps": [{"t_s": 8.0, "duration_s": 2.0}]})


def test_baro_gap(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    s = _run(tmp_path, 20.0, {"baro_gaps": [{"t_s": 5.0, "duration_s": 10.0}]})
    assert not s["sensor_fault_kinds"]
    _assert_honest(s, _clean_run(tmp_path_factory, 20.0))


def test_injector_functions() -> None:
    sc = _scenario(
        5.0,
        {
            "imu_gaps": [{"t_s": 1.0, "duration_s": 0.5}],
            "radar_dropouts": [{"t_s": 2.0, "duration_s": 1.0}],
        },
    )
    inj = FaultInjector(
        sc.faults, 100.0, 50.0, np.radians(400.0), 16 * 9.80665, np.random.default_rng(0)
    )
    imu = ImuSample(1.2, np.array([0.001, -0.002, 0.0]), np.array([0.0, 0.1, 0.098]))
    radar = SpeedSample(2.5, 10.0)
    assert inj.apply([imu, radar]) == []
    later = ImuSample(3.0, imu.dtheta_b, imu.dv_b)
    assert inj.apply([later]) == [later]
    sat = saturate(imu, 0.01, np.radians(400.0), 16 * 9.80665, "gyro")
    np.testing.assert_allclose(sat.dtheta_b, np.array([1, -1, 1]) * np.radians(400.0) * 0.01)
    np.testing.assert_array_equal(sat.dv_b, imu.dv_b)


def test_outlier_keeps_the_sample_validity() -> None:
    """An outlier added to a radar sample without a return leaves it without a return:
    the aligner must still not use it."""
    invalid = SpeedSample(2.5, 10.0, "radar", valid=False)
    spiked = offset_speed(invalid, 5.0)
    assert spiked == SpeedSample(2.5, 15.0, "radar", valid=False)
    assert offset_speed(SpeedSample(1.0, 3.0, "odometer"), -1.0).valid
