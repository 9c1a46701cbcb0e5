"""``vehiclesim campaign``: scenarios x variants x seeds, local or on a Dask cluster.

One job per (scenario, seed): :func:`vehiclesim.analysis.trials.seed_trials` runs that
seed's variants and returns their rows; the rows are stored as each job finishes
(:class:`~vehiclesim.analysis.campaign_table.CampaignTable`), so an interrupted campaign
resumes with the trials it lacks. At the end: ``statistics.json`` and the figures.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from vehiclesim.analysis.trials import VARIANTS
from vehiclesim.scenario import Scenario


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
    progress: TextIO | None = sys.stderr,
) -> dict[str, Any]:
    """Run what ``out`` lacks of the campaign; returns the statistics (also written)."""
    from vehiclesim.analysis.campaign_figures import campaign_figures
    from vehiclesim.analysis.campaign_table import CampaignTable, write_statistics
    from vehiclesim.analysis.executors import run_jobs
    from vehiclesim.analysis.trials import seed_trials

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}: choose from {sorted(VARIANTS)}")
    table = CampaignTable(out)
    done = table.done()
    jobs = []
    # seed-major: a campaign stopped early has the same seeds of every scenario
    for seed in seeds:
        for sc in scenarios:
            if all((sc.name, v, int(seed)) in done for v in variants):
                continue
            keep = str(out / "trials" / sc.name) if keep_logs else None
            jobs.append((sc.model_dump_json(), tuple(variants), int(seed), keep))
    bar = CampaignProgress(len(jobs) * len(variants), progress)
    if done:
        bar._print(f"resuming: {len(done)} trials already in {out}")
    bar.header()
    for _, results in run_jobs(seed_trials, jobs, workers=workers, scheduler=scheduler):
        table.add(results)
        bar.trials_done([r.row for r in results])
    stats = write_statistics(out, table.rows)
    if table.rows:
        campaign_figures(out, table.rows)
    return stats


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
Run again with the same --out to resume: finished trials are kept."""


def add_campaign_parser(sub: Any, scenario_help: str) -> None:
    """The ``campaign`` subcommand on an argparse subparsers object."""
    import argparse

    p = sub.add_parser(
        "campaign",
        help="Monte Carlo campaign: scenarios x variants x seeds, local or on Dask",
        description="Run every (scenario, variant, seed) trial: each seed drives its own car "
        "(terrain and sensor errors from the seed); filter-only variants run on that "
        "drive's log. Local processes by default; --scheduler sends the work to a "
        "dask.distributed cluster (start one from this project's .venv: "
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
        choices=sorted(VARIANTS),
        metavar="VARIANT",
        help=f"settings compared on the same drives: {', '.join(VARIANTS)} (default: full)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="shorten every scenario (s)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="campaign folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, metavar="K", help="local processes")
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="dask.distributed scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--keep-logs", action="store_true", help="keep every trial's run folder")
    p.add_argument("--no-progress", action="store_true", help="no running table on stderr")


def cmd_campaign(args: Any) -> int:
    from vehiclesim.cli import UsageError
    from vehiclesim.scenario import load_scenario, with_overrides

    if args.seeds < 1 or args.first_seed < 0:
        raise UsageError("argument --seeds: must be >= 1 (and --first-seed >= 0)")
    if args.workers < 1:
        raise UsageError("argument --workers: must be >= 1")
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
        progress=None if args.no_progress else sys.stderr,
    )
    for scenario, by_variant in stats.items():
        for variant, s in by_variant.items():
            if "trials" not in s:
                print(f"{scenario} / {variant}: every trial failed ({s['failed']})")
                continue
            rms = "  ".join(
                f"{a[0].upper()} {s[a]['error_rms_arcmin']:.3f}'" for a in ("east", "north", "up")
            )
            ratio = "  ".join(f"{s[a]['rms_over_sigma']:.2f}" for a in ("east", "north", "up"))
            lo, hi = s["nees_band_95"]
            print(
                f"{scenario} / {variant}: {s['trials']} trials; RMS {rms}; RMS/sigma {ratio}; "
                f"NEES {s['nees_mean']:.2f} (95 % band {lo:.2f}-{hi:.2f})"
            )
    print(args.out)
    return 0
