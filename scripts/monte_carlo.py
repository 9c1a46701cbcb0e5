"""Monte Carlo campaign: seeds x variants over each scenario's physical drive.

    .venv/bin/python scripts/monte_carlo.py trajectory1 trajectory2 trajectory3 \
        --seeds 10 --variants full no-nhc no-attitude-diff --root out/mc --workers 2

Prints, per scenario and variant, the statistics of vehiclesim.analysis.campaign (arcmin;
per state in its unit) and writes them to ROOT/statistics.json. Heavy: a 600 s scenario
is one PyBullet drive per seed; the filter-only variants run on that drive's log. An
interrupted campaign resumes where it stopped (finished trials are kept).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from vehiclesim.analysis.campaign import VARIANTS, run_campaign, summarize
from vehiclesim.scenario import load_scenario, with_overrides


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--seeds", type=int, default=10, help="number of trials (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="seeds FIRST..FIRST+N-1 (default 0)")
    p.add_argument("--variants", nargs="+", default=["full"], choices=sorted(VARIANTS))
    p.add_argument("--root", type=Path, default=Path("out/mc"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--duration", type=float, default=None, help="shorten every scenario (s)")
    p.add_argument(
        "--shared-drive",
        action="store_true",
        help="every trial replays the scenario's one drive (sensor noise only); "
        "default: each seed drives its own car",
    )
    args = p.parse_args()
    names = []
    for name in args.scenarios:
        sc = load_scenario(name)
        if args.duration is not None:
            sc = with_overrides(sc, duration_s=args.duration)
        names.append(sc.name)
        t0 = time.perf_counter()
        run_campaign(
            sc,
            range(args.first_seed, args.first_seed + args.seeds),
            args.root,
            args.variants,
            args.workers,
            shared_drive=args.shared_drive,
        )
        print(
            f"{sc.name}: {args.seeds} seeds x {len(args.variants)} variants in "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    stats = summarize(args.root, names, args.variants)
    (args.root / "statistics.json").write_text(json.dumps(stats, indent=2) + "\n")
    for name, by_v in stats.items():
        for v, s in by_v.items():
            print(f"\n== {name} / {v}: {s['seeds']} seeds at {s['t_end_s']:.0f} s")
            for key in (
                "error_rms_arcmin",
                "error_max_arcmin",
                "sigma_mean_arcmin",
                "rms_over_sigma",
                "inside_3sigma_fraction",
                "steady_state_std_arcmin",
                "installation_error_rms_arcmin",
                "installation_sigma_mean_arcmin",
                "installation_within_3sigma_fraction",
                "time_to_1arcmin_EN_5arcmin_U_s_median",
            ):
                vals = "  ".join(f"{k} {x:8.3f}" for k, x in s[key].items())
                print(f"  {key:40s} {vals}")
            print(
                f"  NEES at end (mean over seeds) {s['nees_end_mean']:.2f}, 95% band "
                f"[{s['nees_band_95'][0]:.2f}, {s['nees_band_95'][1]:.2f}]; time inside band "
                f"{s['nees_time_inside_band_fraction']:.2f}"
            )
            for state, st in s["states"].items():
                print(
                    f"  {state:24s} RMS {st['error_rms']:10.3f}  sigma {st['sigma_mean']:10.3f}"
                    f"  ratio {st['rms_over_sigma']:5.2f}  inside 3 sigma "
                    f"{st['inside_3sigma_fraction']:.3f}  warned {st['trials_warned']}"
                    f"  {st['unit']}  {st['status_counts']}"
                )
            print(
                f"  fraction |up| within 3.2/3.4/3.5': {s['fraction_up_within']}; rejected "
                f"updates (mean) {s['rejected_updates_mean']:.1f}"
            )


if __name__ == "__main__":
    main()
