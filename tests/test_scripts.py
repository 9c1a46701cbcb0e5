"""Every script under scripts/ runs, with a short duration, so docs and code cannot drift.

These check that a script starts, does its work and prints; the numbers they measure
are checked by the module tests (and quoted in the issues' closing notes).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"


def _cases(tmp: str) -> dict[str, list[str]]:
    return {
        "allan_check.py": ["--seconds", "60"],
        "bench.py": ["smoke", "--duration", "3", "--repeats", "1", "--work", f"{tmp}/bench"]
        + ["--skip", "pyins", "--campaign-seeds", "2", "--campaign-duration", "2"]
        + ["--campaign-repeats", "1"],
        "bench_align.py": ["--duration", "10", "--log", f"{tmp}/bench_align_log", "--regen"],
        "bench_nav.py": ["2000"],
        "bench_physics.py": ["smoke", "2"],
        "bench_recording.py": ["--duration", "20"],
        "bench_run.py": ["smoke", "--duration", "3", "--out", f"{tmp}/bench_run"],
        "campaign_limits.py": [f"{tmp}/campaign"],
        "campaign_report.py": [f"{tmp}/report_campaign"],
        "car_realism.py": ["--only", "gears", "--seconds", "2", "--out", f"{tmp}/car_realism"],
        "characterize_physics.py": ["--only", "ice-brake"],
        "check_consistency.py": ["smoke", "--duration", "3"],
        "check_scenarios.py": ["smoke", "--until", "3"],
        "covariance_limit.py": [],
        "describe_truth.py": [f"{tmp}/truth_physics.npz"],
        "hour_drive.py": ["--duration", "15", "--out", f"{tmp}/hour"],
        "information_limit.py": ["smoke", "--duration", "4", "--out", f"{tmp}/limit"],
        "tyre_curves.py": [],
        "slip_curve.py": [f"{tmp}/slip_run", "--start", "0", "--scenario", "smoke"],
        "radar_errors.py": ["--duration", "4", "--out", f"{tmp}/radar_errors"],
        "driver_stats.py": ["--duration", "3", "--drivers", "calm"],
        "consistency_over_time.py": ["--scenario", "smoke", "--out", f"{tmp}/ratio.png"]
        + [f"before={tmp}/camp_a", f"after={tmp}/camp_b"],
    }


def test_every_script_has_a_case() -> None:
    have = {p.name for p in SCRIPTS.glob("*.py")}
    # make_car_urdf runs in-process below; golden_summaries is run by tests/test_golden.py;
    # screenshot needs a display and Debian's viewer libraries (docs/viewer.md), which a
    # fresh CI machine has not: its --help runs below
    assert have - set(_cases("x")) == {"make_car_urdf.py", "golden_summaries.py", "screenshot.py"}


def test_screenshot_script_answers_help() -> None:
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / "screenshot.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0 and "--tabs" in proc.stdout, proc.stderr[-2000:]


def _saved_truth(folder: Path) -> None:
    """A short analytic drive's truth_physics.npz, for the scripts that read one."""
    from vehiclesim.pipeline import run_scenario
    from vehiclesim.scenario import load_scenario, with_overrides
    from vehiclesim.truth import analytic as ft

    sc = with_overrides(load_scenario("smoke"), duration_s=8.0)
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(amp=0.3, freq_hz=0.1))
    run_scenario(
        sc,
        out_dir=folder,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )


def _histories(folder: Path) -> None:
    """Two seeds' histories as ``vehiclesim campaign`` writes them (t, err, sigma, P)."""
    import numpy as np

    from vehiclesim.analysis.campaign_table import history_path

    rng = np.random.default_rng(len(str(folder)))
    t = np.arange(0.0, 31.0)
    for seed in (1, 2):
        path = history_path(folder, "smoke", "full", seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        sigma = np.tile([0.3, 0.3, 5.0], (t.size, 1))
        np.savez(
            path,
            t=t,
            err=rng.normal(size=sigma.shape) * sigma,
            sigma=sigma,
            P=np.zeros((t.size, 3, 3)),
        )


def _small_campaign(folder: Path) -> None:
    """A real campaign of one short smoke trial, radar and odometer aiding."""
    from vehiclesim.analysis.campaign_command import run_campaign_command
    from vehiclesim.scenario import load_scenario, with_overrides

    sc = with_overrides(load_scenario("smoke"), duration_s=6.0)
    run_campaign_command([sc], [1], ["full", "odometer"], folder, progress=None)


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(_cases("x")))
def test_script_runs(script: str, tmp_path: Path) -> None:
    args = _cases(str(tmp_path))[script]
    if script == "describe_truth.py":
        _saved_truth(tmp_path)
    if script == "slip_curve.py":  # a run folder's truth log
        _saved_truth(tmp_path / "slip_run")
    if script == "campaign_limits.py":  # a kept drive where a campaign keeps it
        _saved_truth(tmp_path / "campaign" / "trials" / "smoke" / "full" / "seed_001")
    if script == "campaign_report.py":
        _small_campaign(tmp_path / "report_campaign")
    if script == "consistency_over_time.py":  # two campaigns' 1 Hz histories
        _histories(tmp_path / "camp_a")
        _histories(tmp_path / "camp_b")
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip(), "a script must print what it measured"
    if script == "bench.py":  # its campaigns too: 1 and 2 workers and a LocalCluster
        assert proc.stdout.count("steady speed-up") == 2, proc.stdout[-2000:]


def test_make_car_urdf_reproduces_the_committed_urdf(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("make_car_urdf", SCRIPTS / "make_car_urdf.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    module.OUT = tmp_path / "car.urdf"
    module.main()
    assert module.OUT.read_text() == (ROOT / "assets" / "car.urdf").read_text()
