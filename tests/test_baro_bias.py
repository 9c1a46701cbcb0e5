"""A drifting barometer is a bias the filter estimates, not a climb that tilts the SINS.

The barometer's bias is a Markov process that moves metres in minutes; read as white
noise, its trend becomes a vertical speed the constraint turns into pitch (vertical
speed = V times pitch), and the more samples the filter takes as independent, the more
it trusts that trend. With the paper's IMU and radar and a quiet barometer whose bias
wanders fast (0.05 m noise, bias 0.5 m over 60 s: about 0.7 m in two minutes, a false
climb of several mm/s against the 0.4 mm/s the white model believes, 2' of pitch at
10 m/s) every estimated state must end inside its 3 sigma. With the bias folded into
white noise, as before it was a state, the false climb went into the installation x
(5.6 sigma, seed 3) and the vertical accelerometer bias (3.7 sigma).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft


@pytest.mark.parametrize("seed", [3, 4])
def test_a_drifting_barometer_does_not_tilt_the_sins(tmp_path: Path, seed: int) -> None:
    sc = with_overrides(
        load_scenario("smoke"),
        duration_s=120.0,
        **{
            "sensors.baro.noise_m": 0.05,
            "sensors.baro.bias_sigma_m": 0.5,
            "sensors.baro.bias_correlation_s": 60.0,
        },
    )
    motion = ft.VehicleMotion(forward=ft.Profile(c0=10.0))
    s = run_scenario(
        sc,
        seed=seed,
        out_dir=tmp_path,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    err, sig = s["misalignment_error_arcmin"], s["misalignment_sigma_arcmin"]
    for axis in ("east", "north"):
        assert abs(err[axis]) < 3.0 * sig[axis], (axis, err[axis], sig[axis])
    off = {
        name: round(state["error_over_sigma"], 2)
        for name, state in s["states"].items()
        if state["status"] != "not estimated" and abs(state["error_over_sigma"]) >= 3.0
    }
    assert not off, f"outside 3 sigma at the end: {off}"
    # the bias's absolute value is not observable (the height has its own prior), its
    # drift is: its estimate follows inside its sigma all along
    assert s["states"]["baro_bias"]["inside_3sigma_fraction"] > 0.95
