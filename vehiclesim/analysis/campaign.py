"""Monte Carlo campaigns: many seeds, each a physically different drive.

By default each trial seed drives the scenario live in PyBullet (the seed draws the
terrain roughness, the scenario's random disturbances and the sensor errors) as the
first variant; the other variants that change only the filter (``alignment.*``
settings) run the aligner on that drive's own sensor log, so they see the very same
samples at a fraction of the cost. ``shared_drive`` keeps the older study: one drive
(the scenario's own seed, its physics-rate truth saved), replayed through each seed's
sensor errors. Trials run in local worker processes (``workers``); each is a pure
function of (scenario, variant, seed), and a trial whose ``summary.json`` exists is not
run again (an interrupted campaign resumes).

Outputs under ``root``: ``<scenario>/<variant>/seed_NNN/`` (``alignment.csv``,
``summary.json``; the first variant's folder also holds the drive's sensor logs and
truth), ``<scenario>/physics/`` for the shared drive, and :func:`campaign_statistics`
turns them into numbers.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vehiclesim.analysis.campaign_table import chi2_band, nanmedian
from vehiclesim.analysis.trials import VARIANTS, attitude_covariance, seed_trials, time_within
from vehiclesim.output.table import FILE_NAME as TABLE_FILE
from vehiclesim.output.table import read_alignment_table
from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import Scenario, parse_scenario, with_overrides


def physics_truth(scenario: Scenario, root: Path, seed: int | None = None) -> Path:
    """Drive the scenario once in PyBullet (``seed``: this drive's seed; None: the
    scenario's own, the one shared drive) unless already done; returns the
    ``truth_physics.npz`` path. The scenario's JSON is kept beside it, so a changed
    scenario is driven again."""
    out = root / scenario.name / ("physics" if seed is None else f"drives/seed_{seed:03d}")
    npz = out / "truth_physics.npz"
    fingerprint = scenario.model_dump_json()
    stamp = out / "scenario.json"
    if npz.exists() and stamp.exists() and stamp.read_text() == fingerprint:
        return npz
    run_scenario(scenario, seed=scenario.seed if seed is None else seed, out_dir=out, record=False)
    stamp.write_text(fingerprint)
    return npz


def _trial(args: tuple[str, dict[str, object], int, str, str]) -> str:
    scenario_json, overrides, seed, truth, out = args
    if not (Path(out) / "summary.json").exists():
        scenario = parse_scenario(json.loads(scenario_json))
        if overrides:
            scenario = with_overrides(scenario, **overrides)
        run_scenario(scenario, seed=seed, out_dir=out, record=False, truth_replay=truth)
    return out


def _seed_trials(args: tuple[str, tuple[str, ...], int, str]) -> None:
    seed_trials(*args)


def run_campaign(
    scenario: Scenario,
    seeds: Sequence[int],
    root: str | Path,
    variants: Sequence[str] = ("full",),
    workers: int = 2,
    shared_drive: bool = False,
) -> dict[str, list[Path]]:
    """Run every (variant, seed) trial; returns the trial folders by variant.

    By default each seed drives its own car (terrain roughness and the scenario's random
    disturbances drawn from the seed) and draws its own sensor errors, so the spread over
    trials covers physically different drives; the filter-only variants of one seed run
    on that seed's sensor log. ``shared_drive``: every trial replays the scenario's one
    drive (its own seed), for sensor-only studies.
    """
    root = Path(root)
    sc_json = scenario.model_dump_json()

    def folder(v: str, seed: int) -> str:
        return str(root / scenario.name / v / f"seed_{seed:03d}")

    by_variant: dict[str, list[Path]] = {v: [] for v in variants}
    if shared_drive:
        truth = physics_truth(scenario, root)
        jobs = []
        for v in variants:
            for seed in seeds:
                jobs.append((sc_json, VARIANTS[v], int(seed), str(truth), folder(v, int(seed))))
                by_variant[v].append(Path(folder(v, int(seed))))
        _map(_trial, jobs, workers)
        return by_variant
    keep = str(root / scenario.name)
    _map(_seed_trials, [(sc_json, tuple(variants), int(seed), keep) for seed in seeds], workers)
    for v in variants:
        by_variant[v] = [Path(folder(v, int(seed))) for seed in seeds]
    return by_variant


def _map(fn: Any, jobs: list[Any], workers: int) -> list[Any]:
    if workers <= 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(fn, jobs))


# --- statistics ---------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialSeries:
    t: np.ndarray  # (N,) s
    err: np.ndarray  # (N, 3) arcmin, E N U
    sigma: np.ndarray  # (N, 3) arcmin
    P: np.ndarray  # (N, 3, 3) arcmin^2
    alpha: np.ndarray  # (N, 3) arcmin estimate
    alpha_sigma: np.ndarray
    alpha_true: np.ndarray
    rejected: np.ndarray  # (N,) cumulative count
    states: Mapping[str, Mapping[str, Any]]  # summary.json "states": per-state verdicts


def read_trial(folder: Path) -> TrialSeries:
    col = read_alignment_table(folder / TABLE_FILE)
    summary = json.loads((folder / "summary.json").read_text())

    def stack(*names: str) -> np.ndarray:
        return np.stack([col[n] for n in names], axis=1)

    return TrialSeries(
        col["t"],
        stack("err_e", "err_n", "err_u"),
        stack("sigma_e", "sigma_n", "sigma_u"),
        attitude_covariance(col),
        stack("alpha_x", "alpha_y", "alpha_z"),
        stack("alpha_sigma_x", "alpha_sigma_y", "alpha_sigma_z"),
        stack("alpha_true_x", "alpha_true_y", "alpha_true_z"),
        col["rejected_total"],
        summary.get("states") or {},
    )


def state_statistics(trials: Sequence[TrialSeries]) -> dict[str, dict[str, Any]]:
    """Per estimated state over seeds, in the state's unit: RMS of the final error, mean
    final sigma, their ratio, the fraction of (seed, update) samples inside 3 sigma (the
    trials' fractions averaged: every trial has the same updates), the trials that
    warned, and how many trials the state was estimated / unobserved / not estimated in."""
    out: dict[str, dict[str, Any]] = {}
    for name in sorted({k for tr in trials for k in tr.states}):
        rows = [tr.states[name] for tr in trials if name in tr.states]
        status = [r["status"] for r in rows]
        scored = [r for r in rows if r["error"] is not None and r["sigma"] is not None]
        err = np.array([r["error"] for r in scored], dtype=float)
        sig = np.array([r["sigma"] for r in scored], dtype=float)
        inside = [
            r["inside_3sigma_fraction"] for r in rows if r["inside_3sigma_fraction"] is not None
        ]
        rms = float(np.sqrt(np.mean(err**2))) if len(err) else math.nan
        mean_sig = float(np.mean(sig)) if len(sig) else math.nan
        out[name] = {
            "unit": rows[0]["unit"],
            "error_rms": rms,
            "error_mean": float(np.mean(err)) if len(err) else math.nan,
            "sigma_mean": mean_sig,
            "rms_over_sigma": rms / mean_sig if mean_sig > 0 else math.nan,
            "inside_3sigma_fraction": float(np.mean(inside)) if inside else math.nan,
            "trials_warned": int(sum(bool(r["warning"]) for r in rows)),
            "status_counts": {st: status.count(st) for st in sorted(set(status))},
        }
    return out


def campaign_statistics(
    trials: Sequence[TrialSeries], steady_window_s: float = 100.0
) -> dict[str, Any]:
    """Numbers over seeds at the end of the run (arcmin): RMS and max of the error, mean
    filter sigma, steady-state std (over the last ``steady_window_s``, averaged over
    seeds), installation angles, attitude NEES against its chi-square band, time to come
    within 1' (E, N) and 5' (U), rejected updates."""
    n = len(trials)
    end_err = np.array([tr.err[-1] for tr in trials])
    end_sig = np.array([tr.sigma[-1] for tr in trials])
    end_P = np.array([tr.P[-1] for tr in trials])
    nees = np.array([e @ np.linalg.solve(P, e) for e, P in zip(end_err, end_P, strict=True)])
    band = chi2_band(3, n)
    steady = []
    for tr in trials:
        w = tr.t >= tr.t[-1] - steady_window_s
        steady.append(np.std(tr.err[w], axis=0))
    al_err = np.array([tr.alpha[-1] - tr.alpha_true[-1] for tr in trials])
    al_sig = np.array([tr.alpha_sigma[-1] for tr in trials])
    limits = (1.0, 1.0, 5.0)
    t_conv = np.array(
        [[time_within(tr.t, tr.err[:, i], limits[i]) for i in range(3)] for tr in trials]
    )
    # NEES over time, averaged over seeds, on a common time grid (rows align by index)
    m = min(len(tr.t) for tr in trials)
    nees_t = np.mean(
        [[tr.err[k] @ np.linalg.solve(tr.P[k], tr.err[k]) for k in range(m)] for tr in trials],
        axis=0,
    )
    inside = float(np.mean((nees_t >= band[0]) & (nees_t <= band[1])))
    enu = ("east", "north", "up")
    xyz = ("x", "y", "z")

    def d(v: np.ndarray, keys: tuple[str, ...] = enu) -> dict[str, float]:
        return {k: float(x) for k, x in zip(keys, v, strict=True)}

    return {
        "seeds": n,
        "t_end_s": float(trials[0].t[-1]),
        "error_rms_arcmin": d(np.sqrt(np.mean(end_err**2, axis=0))),
        "error_max_arcmin": d(np.max(np.abs(end_err), axis=0)),
        "error_mean_arcmin": d(np.mean(end_err, axis=0)),
        "sigma_mean_arcmin": d(np.mean(end_sig, axis=0)),
        "inside_3sigma_fraction": d(
            np.mean([np.mean(np.abs(tr.err) <= 3.0 * tr.sigma, axis=0) for tr in trials], axis=0)
        ),
        "rms_over_sigma": d(np.sqrt(np.mean(end_err**2, axis=0)) / np.mean(end_sig, axis=0)),
        "steady_state_std_arcmin": d(np.mean(steady, axis=0)),
        "installation_error_rms_arcmin": d(np.sqrt(np.mean(al_err**2, axis=0)), xyz),
        "installation_sigma_mean_arcmin": d(np.mean(al_sig, axis=0), xyz),
        "installation_within_3sigma_fraction": d(
            np.mean(np.abs(al_err) <= 3 * al_sig, axis=0), xyz
        ),
        "nees_end_mean": float(np.mean(nees)),
        "nees_band_95": list(band),
        "nees_time_inside_band_fraction": inside,
        "time_to_1arcmin_EN_5arcmin_U_s_median": d(_nanmedian(t_conv)),
        "rejected_updates_mean": float(np.mean([tr.rejected[-1] for tr in trials])),
        "states": state_statistics(trials),
        "fraction_up_within": {
            str(x): float(np.mean(np.abs(end_err[:, 2]) <= x)) for x in (3.2, 3.4, 3.5)
        },
    }


def load_variant(root: Path, scenario_name: str, variant: str) -> list[TrialSeries]:
    folders = sorted((root / scenario_name / variant).glob("seed_*"))
    return [read_trial(f) for f in folders if (f / "summary.json").exists()]


def summarize(
    root: str | Path, scenario_names: Sequence[str], variants: Sequence[str]
) -> dict[str, Mapping[str, Any]]:
    root = Path(root)
    out: dict[str, dict[str, Any]] = {}
    for name in scenario_names:
        out[name] = {}
        for v in variants:
            trials = load_variant(root, name, v)
            if trials:
                out[name][v] = campaign_statistics(trials)
    return out


def _nanmedian(x: np.ndarray) -> np.ndarray:
    """Median over seeds per column, ignoring nan (never converged)."""
    return np.array([nanmedian(x[:, i]) for i in range(x.shape[1])])
