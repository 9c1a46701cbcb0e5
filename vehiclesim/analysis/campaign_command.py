"""``vehiclesim campaign``: scenarios x variants x seeds, local or on a Dask cluster.

One job per (scenario, seed): :func:`vehiclesim.analysis.trials.seed_trials` runs that
seed's variants and returns their rows; the rows are stored as each job finishes
(:class:`~vehiclesim.analysis.campaign_table.CampaignTable`), so an interrupted campaign
resumes with the trials it lacks. At the end: ``statistics.json`` and the figures.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from vehiclesim.analysis.trials import VARIANTS, drive_key, variant_overrides
from vehiclesim.scenario import Scenario
from vehiclesim.usage import UsageError


@dataclass
class CampaignProgress:
    """Trials done of the total, throughput and the latest rows, on one stream."""

    total: int
    stream: TextIO | None = sys.stderr
    done: int = 0
    t0: float = field(default_factory=time.perf_counter)

    def header(self) -> None:
        cols = ("E [']", "N [']", "U [']", "NEES", "rej", "wall s")
        widths = (7, 7, 7, 6, 4, 7)
        right = " ".join(c.rjust(w) for c, w in zip(cols, widths, strict=True))
        self._print(f"{'scenario':14s} {'variant':18s} {'seed':>5s} {right}")

    def trials_done(self, rows: Sequence[dict[str, Any]]) -> None:
        self.done += len(rows)
        for r in rows:
            if r.get("failure"):
                self._print(
                    f"{r['scenario']:14s} {r['variant']:18s} {r['seed']:5d} FAILED {r['failure']}"
                )
                continue
            rej = sum(v for k, v in r.items() if k.startswith("rejected_"))
            self._print(
                f"{r['scenario']:14s} {r['variant']:18s} {r['seed']:5d} "
                f"{r['error_east_arcmin']:7.3f} {r['error_north_arcmin']:7.3f} "
                f"{r['error_up_arcmin']:7.2f} {r['nees']:6.2f} {rej:4d} {r['wall_time_s']:7.1f}"
            )
        minutes = (time.perf_counter() - self.t0) / 60.0
        rate = self.done / minutes if minutes > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        self._print(
            f"[{self.done}/{self.total} trials] {rate:.2f} trials/min, about {left:.0f} min left"
        )

    def _print(self, text: str) -> None:
        if self.stream is not None:
            print(text, file=self.stream, flush=True)


def run_campaign_command(
    scenarios: Sequence[Scenario],
    seeds: Sequence[int],
    variants: Sequence[str],
    out: Path,
    *,
    workers: int = 1,
    scheduler: Any = None,
    keep_logs: bool = False,
    drives: Path | None = None,
    shared_drive: bool = False,
    progress: TextIO | None = sys.stderr,
) -> dict[str, Any]:
    """Run what ``out`` lacks of the campaign; returns the statistics (also written).
    ``drives``: an earlier campaign folder (run with ``keep_logs``) whose kept drives are
    replayed instead of driven again (:func:`kept_drive`). ``shared_drive``: every seed
    replays one drive of each scenario (its own seed, driven once into
    ``out/shared_drive/``) through its own sensor errors: a sensor-only study."""
    from vehiclesim.analysis.campaign_table import CampaignTable, write_statistics
    from vehiclesim.analysis.executors import run_jobs
    from vehiclesim.analysis.trials import seed_trials

    for v in variants:
        variant_overrides(v)  # a ValueError naming the unknown or contradictory part
    if shared_drive and drives is not None:
        raise ValueError("shared_drive and drives exclude each other")
    table = CampaignTable(out)
    shared = {sc.name: shared_drive_truth(sc, out) for sc in scenarios} if shared_drive else {}
    done = table.done()
    jobs = []
    # seed-major: a campaign stopped early has the same seeds of every scenario
    for seed in seeds:
        for sc in scenarios:
            if all((sc.name, v, int(seed)) in done for v in variants):
                continue
            keep = str(out / "trials" / sc.name) if keep_logs else None
            if shared_drive:  # one drive for every variant, whatever its drive settings
                replays = {drive_key(v): shared[sc.name] for v in variants}
            else:
                replays = None if drives is None else kept_drives(drives, sc, variants, int(seed))
            jobs.append((sc.model_dump_json(), tuple(variants), int(seed), keep, replays))
    bar = CampaignProgress(len(jobs) * len(variants), progress)
    if done:
        bar._print(f"resuming: {len(done)} trials already in {out}")
    bar.header()
    finished = run_jobs(
        seed_trials, jobs, workers=workers, scheduler=scheduler, meanwhile=_import_figures
    )
    for _, results in finished:
        table.add(results)
        bar.trials_done([r.row for r in results])
    stats = write_statistics(out, table.rows)
    if table.rows:
        from vehiclesim.analysis.campaign_figures import campaign_figures

        # the local workers are free now; a cluster's need not see this disk
        campaign_figures(out, table.rows, workers=workers if scheduler is None else 1)
    return stats


def _import_figures() -> None:
    """matplotlib's import (about 0.6 s) while the workers run the first trials, not in
    front of them."""
    import vehiclesim.analysis.campaign_figures  # noqa: F401


# --- command line -----------------------------------------------------------------------

CAMPAIGN_OUTPUTS = """\
campaign folder (--out DIR):
  trials.parquet, trials.csv  one row per trial (scenario, variant, seed): final error and
                   sigma E/N/U [arcmin], NEES, per-state error/sigma/status, times to
                   converge within 1' (tilt) and 5' (up), rejected updates by
                   measurement, wall time, version, commit; rewritten after every seed
  statistics.json  per scenario and variant: RMS error, mean sigma, RMS/sigma, NEES and
                   its 95 % band, per-state figures, convergence times, rejections
  errors_<scenario>.png, convergence_<scenario>.png   figures
  histories/       per trial the error and sigma at 1 Hz (the convergence envelope)
  trials/          with --keep-logs: every trial's run folder (sensor logs, summary)
  shared_drive/    with --shared-drive: the one drive of each scenario
Run again with the same --out to resume: finished trials are kept."""


def kept_drive(drives: Path, scenario: Scenario, variant: str, seed: int) -> str | None:
    """The ``truth_physics.npz`` of (scenario, seed) in an earlier campaign folder
    ``drives`` (its ``variant`` trial, as ``--keep-logs`` keeps it), or None when it has
    none. A kept drive of another duration is an error, not a silent mismatch."""
    folder = drives / "trials" / scenario.name / variant / f"seed_{seed:03d}"
    npz = folder / "truth_physics.npz"
    if not (npz.exists() and (folder / "summary.json").exists()):
        return None
    sim_time = json.loads((folder / "summary.json").read_text()).get("sim_time_s")
    if sim_time is None or abs(float(sim_time) - scenario.duration_s) > 0.01:
        raise ValueError(
            f"--drives: {folder} drove {sim_time} s, the campaign's {scenario.name} runs "
            f"{scenario.duration_s} s"
        )
    return str(npz)


def kept_drives(
    drives: Path, scenario: Scenario, variants: Sequence[str], seed: int
) -> dict[str, str]:
    """Per :func:`~vehiclesim.analysis.trials.drive_key` of ``variants``, a kept drive of
    (scenario, seed) in the earlier campaign folder ``drives`` driven with those very
    drive settings (whichever of its variant folders holds one: ``nervous-driver+odometer``
    replays the drive kept under ``nervous-driver``); a drive setting it has none of is
    left out (driven). Folders of variants this version does not know are passed over."""
    wanted = {drive_key(v) for v in variants}
    found: dict[str, str] = {}
    root = drives / "trials" / scenario.name
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        try:
            key = drive_key(folder.name)
        except ValueError:
            continue
        if key in wanted and key not in found:
            npz = kept_drive(drives, scenario, folder.name, seed)
            if npz is not None:
                found[key] = npz
    return found


def shared_drive_truth(scenario: Scenario, out: Path) -> str:
    """The ``truth_physics.npz`` of one drive of ``scenario`` (its own seed) under
    ``out/shared_drive/<name>``, driven unless already there for this very scenario (its
    JSON is kept beside it: a changed scenario is driven again)."""
    from vehiclesim.pipeline import run_scenario

    folder = out / "shared_drive" / scenario.name
    npz, stamp = folder / "truth_physics.npz", folder / "scenario.json"
    fingerprint = scenario.model_dump_json()
    if not (npz.exists() and stamp.exists() and stamp.read_text() == fingerprint):
        run_scenario(
            scenario, seed=scenario.seed, out_dir=folder, record=False, save_physics_truth=True
        )
        stamp.write_text(fingerprint)
    return str(npz)


def add_campaign_parser(sub: Any, scenario_help: str) -> None:
    """The ``campaign`` subcommand on an argparse subparsers object."""
    import argparse

    p = sub.add_parser(
        "campaign",
        help="Monte Carlo campaign: scenarios x variants x seeds, local or on Dask",
        description="Run every (scenario, variant, seed) trial: each seed drives its own car "
        "(terrain and sensor errors from the seed); variants that differ only in the "
        "filter (gating, constraint, radar or odometer aiding) share that drive. Local "
        "processes by default; --scheduler sends the work to a dask.distributed cluster "
        "(start one from this project's .venv: "
        "`dask scheduler` and `dask worker tcp://HOST:8786`).",
        epilog=CAMPAIGN_OUTPUTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help=scenario_help)
    p.add_argument("--seeds", type=int, default=10, metavar="N", help="trials per scenario")
    p.add_argument("--first-seed", type=int, default=0, metavar="S", help="seeds S..S+N-1")
    p.add_argument(
        "--variants",
        nargs="+",
        default=["full"],
        metavar="VARIANT",
        help=f"settings compared on the same drives: {', '.join(VARIANTS)}, or several "
        "joined with + (nervous-driver+odometer; default: full)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="shorten every scenario (s)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="campaign folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, metavar="K", help="local processes")
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="dask.distributed scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--keep-logs", action="store_true", help="keep every trial's run folder")
    p.add_argument(
        "--drives",
        type=Path,
        metavar="DIR",
        help="an earlier campaign folder run with --keep-logs: replay its kept drives "
        "(same seed, same sensor samples) instead of driving them again, e.g. after a "
        "filter change; seeds it lacks are driven",
    )
    p.add_argument(
        "--shared-drive",
        action="store_true",
        help="a sensor-only study: one drive per scenario (its own seed), replayed through "
        "every seed's sensor errors (default: each seed drives its own car)",
    )
    p.add_argument("--no-progress", action="store_true", help="no running table on stderr")


def cmd_campaign(args: Any) -> int:
    from vehiclesim.scenario import load_scenario, with_overrides

    if args.seeds < 1 or args.first_seed < 0:
        raise UsageError("argument --seeds: must be >= 1 (and --first-seed >= 0)")
    if args.workers < 1:
        raise UsageError("argument --workers: must be >= 1")
    if args.shared_drive and args.drives is not None:
        raise UsageError("argument --shared-drive: not allowed with --drives")
    for v in args.variants:
        try:
            variant_overrides(v)
        except ValueError as e:
            raise UsageError(f"argument --variants: {e}") from None
    scenarios = []
    for name in args.scenarios:
        sc = load_scenario(name)
        scenarios.append(
            sc if args.duration is None else with_overrides(sc, duration_s=args.duration)
        )
    stats = run_campaign_command(
        scenarios,
        range(args.first_seed, args.first_seed + args.seeds),
        args.variants,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        keep_logs=args.keep_logs,
        drives=args.drives,
        shared_drive=args.shared_drive,
        progress=None if args.no_progress else sys.stderr,
    )
    for line in statistics_lines(stats):
        print(line)
    print(args.out)
    return 0


def statistics_lines(stats: dict[str, dict[str, Any]]) -> list[str]:
    """The campaign's statistics as text: per scenario and variant the misalignment over
    seeds (RMS, mean sigma, their ratio, (seed, time) samples inside 3 sigma, NEES against
    its band), then per state (RMS and mean error, mean sigma, ratio, inside 3 sigma,
    trials that warned, status counts)."""
    axes = ("east", "north", "up")
    lines = []
    for scenario, by_variant in stats.items():
        for variant, s in by_variant.items():
            if "trials" not in s:
                lines.append(f"{scenario} / {variant}: every trial failed ({s['failed']})")
                continue

            def three(key: str, fmt: str, s: dict[str, Any] = s) -> str:
                return " / ".join(format(s[a][key], fmt) for a in axes)

            lo, hi = s["nees_band_95"]
            line = (
                f"{scenario} / {variant}: {s['trials']} trials ({s['failed']} failed); E/N/U "
                f"RMS {three('error_rms_arcmin', '.3f')}', "
                f"mean {three('error_mean_arcmin', '.3f')}', "
                f"sigma {three('sigma_mean_arcmin', '.3f')}', "
                f"RMS/sigma {three('rms_over_sigma', '.2f')}"
            )
            inside = s.get("inside_3sigma_fraction")
            if inside:
                line += f", inside 3 sigma {' / '.join(f'{inside[a]:.3f}' for a in axes)}"
            line += f"; NEES {s['nees_mean']:.2f} (95 % band {lo:.2f}-{hi:.2f})"
            if "nees_time_inside_band_fraction" in s:
                line += f", time in band {s['nees_time_inside_band_fraction']:.2f}"
            lines.append(line)
            for name, st in s["states"].items():
                status = ", ".join(f"{k} {v}" for k, v in st["status"].items())
                if not st["estimated_in"]:
                    lines.append(f"    {name:28s} {status}")
                    continue
                lines.append(
                    f"    {name:28s} RMS {st['error_rms']:10.4g} mean {st['error_mean']:10.4g} "
                    f"sigma {st['sigma_mean']:10.4g} ratio {st['rms_over_sigma']:5.2f} "
                    f"inside {st['inside_3sigma_fraction']:.3f} warned {st['warned']}  ({status})"
                )
    return lines
