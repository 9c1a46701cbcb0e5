"""The vehiclesim command line, the progress line, the results table, summary.json."""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from vehiclesim import cli
from vehiclesim.output import console
from vehiclesim.output.summary import (
    RAD_TO_ARCMIN,
    build_summary,
    steady_state_std,
    validate,
    within_bound_fraction,
    write_json_atomic,
)
from vehiclesim.scenario import scenario_names

ROOT = Path(__file__).resolve().parent.parent
ARCMIN = math.radians(1.0 / 60.0)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    """The command as a user runs it (fresh interpreter, real exit status and stderr)."""
    return subprocess.run(
        [sys.executable, "-m", "vehiclesim.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,  # the exit status is what the tests check
    )


def _summary(**kw: object) -> dict:
    args: dict = {
        "scenario": "trajectory1",
        "seed": 3,
        "sim_time_s": 600.0,
        "wall_time_s": 20.0,
        "misalignment_error_rad": np.array([0.5, 0.4, 3.2]) * ARCMIN,
        "misalignment_sigma_rad": np.array([0.35, 0.35, 8.7]) * ARCMIN,
        "installation_estimate_rad": np.array([3.1, 0.0, 4.8]) * ARCMIN,
        "installation_sigma_rad": np.array([1.7, 60.0, 2.8]) * ARCMIN,
        "installation_truth_rad": np.array([3.0, 10.0, 5.0]) * ARCMIN,
        "rejected_updates": {"velocity": 2, "nhc": 1},
        "aiding": "radar",
        "flags": {"nhc": True, "attitude_difference": True},
    }
    args.update(kw)
    return build_summary(**args)


# --- command line -------------------------------------------------------------------
def test_list_prints_every_scenario() -> None:
    res = _cli("list")
    assert res.returncode == 0, res.stderr
    for name in scenario_names():
        assert any(line.startswith(name) for line in res.stdout.splitlines()), name


def test_help_names_subcommands_and_output_files() -> None:
    res = _cli("--help")
    assert res.returncode == 0
    for word in ("run", "align", "list", "report", "--help lists the files it writes"):
        assert word in res.stdout
    res = _cli("run", "--help")
    assert res.returncode == 0
    for opt in ("--seed", "--duration", "--no-nhc", "--aiding", "--no-record", "--out"):
        assert opt in res.stdout
    run_files = ("summary.json", "alignment.csv", "recording.rrd", "imu.", "truth.", "log.json")
    figures = ("misalignment_error.png", "rejected_updates.png", "states/<state>.png")
    for name in run_files + figures + (".venv/bin/rerun DIR/recording.rrd",):
        assert name in res.stdout, name
    # align writes no sensor logs and no truth: its help does not claim them.
    res = _cli("align", "--help")
    assert res.returncode == 0
    for name in run_files[:3] + figures:
        assert name in res.stdout, name
    for name in ("imu.", "truth.", "log.json", "truth_physics"):
        assert name not in res.stdout, name
    res = _cli("report", "--help")
    assert all(name in res.stdout for name in figures)
    assert "summary.json" not in res.stdout


def test_bad_scenario_file_exits_2_naming_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "bad"\nduration_s = 60\n[route]\nsegments = [{ length_m = 100 }]\n'
        "[[speed_profile]]\nt_s = 0\nspeed_mps = 99\n"
    )
    res = _cli("run", str(bad), "--no-progress")
    assert res.returncode == 2
    assert "speed_profile.0.speed_mps" in res.stderr
    assert "40" in res.stderr  # the allowed maximum is shown
    assert "Traceback" not in res.stderr


def test_unknown_scenario_and_bad_option_exit_2_with_choices() -> None:
    res = _cli("run", "no-such-scenario")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert all(name in res.stderr for name in scenario_names())
    res = _cli("run", "smoke", "--aiding", "laser")
    assert res.returncode == 2 and "radar" in res.stderr and "odometer" in res.stderr


def test_report_on_a_folder_without_results_exits_2(tmp_path: Path) -> None:
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 2


def test_run_passes_overrides_to_the_runner(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The CLI's own plumbing, checked against a stand-in runner module: the scenario it
    # hands over must carry every override.
    calls: list[dict] = []

    def run_scenario(scenario, **kw):  # type: ignore[no-untyped-def]
        calls.append({"scenario": scenario, **kw})
        return _summary(scenario=scenario.name, seed=kw["seed"])

    fake = types.ModuleType("vehiclesim.pipeline")
    fake.run_scenario = run_scenario  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "vehiclesim.pipeline", fake)
    out = tmp_path / "out"
    argv = ["run", "smoke", "--out", str(out), "--seed", "11", "--duration", "12.5"]
    argv += ["--no-nhc", "--aiding", "odometer", "--ideal-sensors", "--no-record"]
    argv += ["--no-progress", "--no-report"]
    assert cli.main(argv) == 0
    (call,) = calls
    sc = call["scenario"]
    assert (sc.seed, sc.duration_s, call["seed"]) == (11, 12.5, 11)
    assert sc.alignment.use_nhc is False and sc.alignment.aiding == "odometer"
    assert sc.sensors.ideal is True and sc.alignment.use_attitude_difference is True
    assert call["record"] is False and call["progress"] is None and call["out_dir"] == out
    assert "misalignment error [arcmin]" in capsys.readouterr().out


# --- progress line and results table ---------------------------------------------
def test_progress_throttles_and_formats() -> None:
    stream = io.StringIO()  # not a terminal: one line per log interval
    p = console.Progress(stream, log_interval_s=5.0)
    for k in range(100):  # 10 s of wall time in 0.1 s steps
        p(t=k * 3.0, duration=600.0, wall_elapsed=k * 0.1, err_arcmin=[0.5, -0.4, 3.2])
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2  # at 0 s and 5 s wall
    assert "150.0/600 s" in lines[1] and "30.0x real time" in lines[1]
    assert "E   +0.50'" in lines[1] and "U   +3.20'" in lines[1]
    p(t=600.0, duration=600.0, wall_elapsed=10.01)  # the end is always drawn
    assert "600.0/600 s" in stream.getvalue().splitlines()[-1]


def test_results_table_is_aligned_and_shows_values() -> None:
    text = console.format_results(_summary())
    lines = text.splitlines()
    table = [ln for ln in lines if "[arcmin]" in ln]
    assert any(ln.startswith("misalignment error [arcmin]") for ln in table)
    # Numbers right-aligned in columns: every row of the table has the same length.
    assert len({len(ln) for ln in table if "truth" not in ln}) == 1
    row = next(ln for ln in table if ln.startswith("misalignment error"))
    assert row.split()[-3:] == ["0.500", "0.400", "3.200"]
    assert "velocity 2" in text and "nhc 1" in text


# --- summary.json ---------------------------------------------------------------------
def test_summary_schema_and_units() -> None:
    s = _summary()
    for key in (
        "scenario",
        "seed",
        "sim_time_s",
        "wall_time_s",
        "misalignment_error_arcmin",
        "misalignment_sigma_arcmin",
        "installation_angle_arcmin",
        "rejected_updates",
        "version",
    ):
        assert key in s, key
    # 1e-9 arcmin: float round trip rad -> arcmin.
    assert s["misalignment_error_arcmin"]["up"] == pytest.approx(3.2, abs=1e-9)
    assert s["installation_angle_arcmin"]["truth"]["z"] == pytest.approx(5.0, abs=1e-9)
    assert s["rejected_updates_total"] == 3
    json.dumps(s, allow_nan=False)  # JSON-ready as is


def test_summary_without_truth_has_nulls() -> None:
    s = _summary(misalignment_error_rad=None, installation_truth_rad=None)
    assert s["misalignment_error_arcmin"] == {"east": None, "north": None, "up": None}
    assert s["installation_angle_arcmin"]["truth"]["y"] is None


def test_summary_rejects_non_finite_numbers_naming_the_key() -> None:
    with pytest.raises(ValueError, match="wall_time_s"):
        _summary(wall_time_s=float("inf"))
    with pytest.raises(ValueError, match=r"summary\.extra_thing\.a"):
        validate({"extra_thing": {"a": float("nan")}})


def test_summary_history_statistics() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 600.0, 0.1)
    sigma = np.full((t.size, 3), 1.0)
    err = rng.normal(0.0, 1.0, (t.size, 3))
    std = steady_state_std(t, err, 100.0)
    # 1000 samples: the sample std of N(0, 1) is within 0.1 of 1 (about 4.5 of its sigma).
    assert np.allclose(std, 1.0, atol=0.1)
    frac = within_bound_fraction(err, sigma, 3.0)
    # Gaussian: 99.73 % inside 3 sigma; 6000 samples, the fraction's sigma is 0.0007.
    assert np.allclose(frac, 0.9973, atol=0.003)
    s = _summary(error_history=(t, err * RAD_TO_ARCMIN**-1, sigma * RAD_TO_ARCMIN**-1))
    assert s["misalignment_steady_state_std_arcmin"]["east"] == pytest.approx(std[0], rel=1e-9)


def test_write_json_atomic_replaces_whole_file(tmp_path: Path) -> None:
    path = tmp_path / "run" / "summary.json"
    write_json_atomic(path, _summary(seed=1))
    write_json_atomic(path, _summary(seed=2))
    assert json.loads(path.read_text())["seed"] == 2
    assert os.listdir(path.parent) == ["summary.json"]  # no temporary files left behind
    with pytest.raises(ValueError):
        write_json_atomic(path, {"bad": float("nan")})
    # A failed write leaves the previous file intact and no temporary behind.
    assert json.loads(path.read_text())["seed"] == 2
    assert os.listdir(path.parent) == ["summary.json"]


def test_progress_rate_is_recent_not_a_running_average() -> None:
    stream = io.StringIO()
    p = console.Progress(stream, log_interval_s=2.0)
    # 20 s of set-up before the first step, then 10x real time.
    p(t=0.0, duration=600.0, wall_elapsed=20.0)
    for k in range(1, 11):
        p(t=10.0 * k, duration=600.0, wall_elapsed=20.0 + k)
    lines = stream.getvalue().splitlines()
    assert "- real time" in lines[0]  # nothing to measure a rate over yet
    # A running average would read 100 / 30 = 3.3x.
    assert all("10.0x real time" in ln for ln in lines[1:]), lines


def test_results_table_marks_states_not_to_trust() -> None:
    summary = _summary()
    summary["aiding"] = "odometer"
    summary["radar_scale_factor_ppm"] = {"estimate": 120.0, "sigma": 900.0, "truth": 400.0}
    summary["states"] = {
        "installation_x": {"status": "estimated", "error_over_sigma": 4.2, "warning": False},
        "installation_y": {"status": "not estimated", "error_over_sigma": 0.1},
        "installation_z": {"status": "estimated", "error_over_sigma": 0.4, "warning": False},
        "odometer_scale_factor": {"status": "unobserved", "error_over_sigma": 0.3},
    }
    lines = console.format_results(summary).splitlines()
    row = next(ln for ln in lines if ln.startswith("installation estimate")).split()
    assert row[3:] == ["3.100", "OUT", "0.000", "n/e", "4.800"]  # z: to be trusted, no mark
    assert "odometer scale factor [ppm]: estimate 120 unobs, sigma 900, truth 400" in lines
    assert any(ln.startswith("marks: OUT = more than 3 sigma") for ln in lines)


def test_results_of_a_log_say_aligned_not_simulated() -> None:
    summary = _summary()
    summary["source"] = "log out/t2"
    text = console.format_results(summary)
    assert "aligned a log of" in text and "simulated" not in text


def test_a_warning_on_an_unobserved_state_says_the_truth_lies_beyond_the_prior() -> None:
    """An unobserved state's sigma is still its prior's: outside 3 sigma is the drawn
    truth's doing, which the warning says; an observed state's warning does not."""
    state = {
        "warning": True,
        "longest_outside_3sigma_s": 119.0,
        "longest_outside_from_s": 481.5,
        "error_over_sigma": 3.38,
    }
    lines = console.state_lines(
        {
            "radar_scale_factor": {**state, "status": "unobserved"},
            "installation_x": {**state, "status": "estimated"},
        }
    )
    unobserved = [ln for ln in lines if ln.startswith("warning: radar_scale_factor")]
    observed = [ln for ln in lines if ln.startswith("warning: installation_x")]
    assert len(unobserved) == len(observed) == 1
    assert "for 119 s from t = 481.5 s" in unobserved[0]
    assert unobserved[0].endswith("the truth itself lies beyond 3 sigma of the prior")
    assert "prior" not in observed[0]
