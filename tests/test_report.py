"""Report figures from synthetic run folders (alignment.csv + summary.json)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from vehiclesim.output.report import make_report
from vehiclesim.output.run_folder import load_run, run_labels, state_status
from vehiclesim.output.table import read_alignment_table

AXES = ("x", "y", "z")


def write_synthetic_run(
    folder: Path, rng: np.random.Generator, *, nhc: bool, n: int = 600, truth: bool = True
) -> Path:
    """A run folder with a converging error inside a shrinking 3 sigma, at 1 Hz."""
    folder.mkdir(parents=True)
    t = np.arange(n, dtype=float)
    sigma = 60.0 * np.exp(-t / 60.0) + (0.3 if nhc else 3.0)  # arcmin
    header = ["t", "err_e", "err_n", "err_u", "sigma_e", "sigma_n", "sigma_u"]
    header += [f"alpha_{a}" for a in AXES] + [f"alpha_sigma_{a}" for a in AXES]
    header += [f"alpha_true_{a}" for a in AXES]
    header += ["dk", "dk_sigma", "dk_true"]
    for g in ("eps", "nabla"):
        header += [f"{g}_{a}" for a in AXES] + [f"{g}_sigma_{a}" for a in AXES]
        header += [f"{g}_true_{a}" for a in AXES]
    header += ["rejected_total"]
    alpha_true = np.array([3.0, 10.0, 5.0])
    with open(folder / "alignment.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in range(n):
            s = sigma[i]
            err = rng.normal(0.0, 0.5 * s, 3)
            row = [t[i], *(err if truth else ["", "", ""]), s, s, 3 * s]
            row += list(alpha_true + rng.normal(0, 0.5 * s, 3)) + [s] * 3
            row += list(alpha_true) if truth else ["", "", ""]
            row += [1e-3 * (1 - np.exp(-t[i] / 100)), 1e-3, 1e-3 if truth else ""]
            row += [0.03, 0.01, -0.02, 0.01, 0.01, 0.01] + (
                [0.03, 0.01, -0.02] if truth else [""] * 3
            )
            row += [50, -80, 20, 30, 30, 30] + ([60, -70, 20] if truth else [""] * 3)
            row += [i // 100]
            w.writerow(row)
    summary = {"scenario": "trajectory1", "seed": 1, "aiding": "radar", "flags": {"nhc": nhc}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_read_alignment_csv_empty_cells_are_nan(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    run = write_synthetic_run(tmp_path / "a", rng, nhc=True, n=5, truth=False)
    cols = read_alignment_table(run / "alignment.csv")
    assert cols["t"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert np.isnan(cols["err_e"]).all()
    assert np.isfinite(cols["sigma_e"]).all()


def test_labels_come_from_the_differing_flag(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    a = load_run(write_synthetic_run(tmp_path / "a", rng, nhc=True, n=3))
    b = load_run(write_synthetic_run(tmp_path / "b", rng, nhc=False, n=3))
    assert run_labels([a, b]) == ["with constraint", "without constraint"]
    # Identical summaries cannot be told apart by content: fall back to folder names.
    c = load_run(write_synthetic_run(tmp_path / "c", rng, nhc=True, n=3))
    labels = run_labels([a, c])
    assert len(set(labels)) == 2 and "a" in labels[0] and "c" in labels[1]


@pytest.mark.slow
def test_make_report_writes_readable_pngs(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    runs = [
        write_synthetic_run(tmp_path / "with_nhc", rng, nhc=True),
        write_synthetic_run(tmp_path / "without_nhc", rng, nhc=False),
    ]
    out = tmp_path / "report"
    paths = make_report(runs, out)
    names = {p.name for p in paths}
    assert {
        "misalignment_error.png",
        "misalignment_error_steady.png",
        "installation_angles.png",
        "sensor_errors.png",
        "rejected_updates.png",
    } <= names
    # The installation sigmas shrink (60 -> 0.3 arcmin): each angle has its own figure; the
    # other sigmas stay at their first value (unobserved): none.
    states = {f"{p.parent.name}/{p.name}" for p in paths if p.parent.name == "states"}
    assert states == {f"states/installation_{a}.png" for a in AXES}
    for p in paths:
        assert p.parent in (out, out / "states") and p.exists()
        # A figure with axes, lines and text compresses to well over 20 kB; a blank one
        # to a few kB.
        assert p.stat().st_size > 20_000, p
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05  # not a blank canvas
    # drawn in two processes: the same figures, byte for byte
    twice = make_report(runs, tmp_path / "report2", workers=2)
    assert [p.relative_to(tmp_path / "report2") for p in twice] == [
        p.relative_to(out) for p in paths
    ]
    for a, b in zip(paths, twice, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


@pytest.mark.slow
def test_make_report_without_truth_still_plots_sigma(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    run = write_synthetic_run(tmp_path / "log", rng, nhc=True, n=50, truth=False)
    paths = make_report([run], tmp_path / "out")
    assert any(p.name == "misalignment_error.png" for p in paths)


def test_make_report_rejects_a_folder_without_csv(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="alignment.csv"):
        make_report([tmp_path], tmp_path / "out")


def _with_states(folder: Path, aiding: str, states: dict) -> Path:
    summary = json.loads((folder / "summary.json").read_text())
    summary.update(aiding=aiding, states=states)
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_state_verdicts_come_from_the_summary(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    states = {
        "installation_y": {"status": "not estimated", "error_over_sigma": 0.7},
        "gyro_drift_z": {"status": "unobserved", "error_over_sigma": 0.7},
        "accel_bias_z": {
            "status": "estimated",
            "error_over_sigma": 2.1,
            "warning": True,
            "longest_outside_3sigma_s": 207.0,
        },
        "accel_bias_x": {"status": "estimated", "error_over_sigma": -4.0, "warning": False},
        "installation_x": {
            "status": "estimated",
            "error_over_sigma": 0.5,
            "inside_3sigma_fraction": 0.99,
        },
        "odometer_scale_factor": {"status": "estimated", "error_over_sigma": 0.2},
    }
    run = load_run(
        _with_states(write_synthetic_run(tmp_path / "a", rng, nhc=True, n=20), "odometer", states)
    )
    assert state_status(run, "alpha_y")["text"].startswith("NOT ESTIMATED")
    assert state_status(run, "eps_z")["text"].startswith("UNOBSERVED")
    v = state_status(run, "nabla_z")  # back inside at the end, but out for 207 s
    assert v["outside"] and v["text"] == "OUTSIDE 3σ (error / σ = +2.1 at the end), out for 207 s"
    assert state_status(run, "nabla_x")["outside"]
    v = state_status(run, "alpha_x")
    assert not v["outside"] and v["text"] == "inside 3σ (error / σ = +0.5, 99 % of updates inside)"
    # scored against the configured angle plus the ride angle, drawn against the configured
    states["installation_z"] = {
        "status": "estimated",
        "error_over_sigma": 0.5,
        "sigma": 0.5,
        "error_vs_configured": 1.0,
        "inside_3sigma_fraction": 1.0,
    }
    run = load_run(_with_states(tmp_path / "a", "odometer", states))
    assert state_status(run, "alpha_z")["text"] == (
        "inside 3σ (error / σ = +0.5 with the ride angle, +2.0 as drawn, 100 % of updates inside)"
    )
    # The scale factor is the odometer's on an odometer run.
    assert not state_status(run, "dk")["outside"]


def test_without_states_a_sigma_near_its_prior_is_unobserved(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    run = load_run(write_synthetic_run(tmp_path / "a", rng, nhc=True, n=300))
    assert state_status(run, "alpha_x")["status"] == "estimated"  # 60.3 -> 0.3 arcmin
    run.columns["alpha_sigma_x"] = np.full(300, 15.0)
    assert state_status(run, "alpha_x")["status"] == "unobserved"


@pytest.mark.slow
def test_odometer_runs_name_their_scale_factor(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    states = {
        "installation_y": {"status": "not estimated"},
        "odometer_scale_factor": {"status": "estimated", "error_over_sigma": 0.3},
    }
    folder = _with_states(
        write_synthetic_run(tmp_path / "odo", rng, nhc=True, n=100), "odometer", states
    )
    paths = make_report([folder], tmp_path / "out")
    names = {f"{p.parent.name}/{p.name}" for p in paths}
    assert "states/odometer_scale_factor.png" in names
    assert "states/radar_scale_factor.png" not in names
    assert "states/installation_y.png" not in names  # not estimated: no figure of its own
