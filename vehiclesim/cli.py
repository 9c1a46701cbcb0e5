"""The ``vehiclesim`` command: run scenarios, re-align recorded logs, list, report.

Heavy modules (the pipeline, PyBullet, rerun, matplotlib) are imported inside the
subcommands, so ``vehiclesim list`` and ``--help`` answer at once.
Exit status: 0 success; 1 a run failed (no honest result: its summary says
"status": "failed" and why); 2 bad input (arguments, a malformed scenario or sensor log, an
output folder it must not write into), one line naming the file and field, no traceback;
130 interrupted by Ctrl-C, 143 by SIGTERM (the recording written so far stays readable).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from vehiclesim.analysis.campaign_command import add_campaign_parser, cmd_campaign
from vehiclesim.output.console import Progress, format_results
from vehiclesim.scenario import ScenarioError, load_scenario, scenario_names, with_overrides
from vehiclesim.usage import UsageError

_COMMON_OUTPUTS = """\
  summary.json     final results (written last, atomically): misalignment error and filter
                   sigma (arcmin, E/N/U), every state's estimate, sigma, truth and verdict
                   (states: estimated / unobserved / not estimated, inside 3 sigma),
                   rejected updates, health, flags, timing
  alignment.csv    the filter's history at its update rate (error, sigma, estimates, truth)
  recording.rrd    Rerun recording streamed as the run goes; readable even if the run was
                   killed; open with: .venv/bin/rerun DIR/recording.rrd
"""
_REPORT_FILES = """\
  misalignment_error.png         |error| and 3 sigma, E/N/U, whole run, log scale
  misalignment_error_steady.png  signed error and +/-3 sigma, second half scaled
  installation_angles.png        installation angles x/y/z with truth and verdicts
  sensor_errors.png              aiding sensor's scale factor, gyro drift, accel bias
  rejected_updates.png           gate rejections over time and by measurement
  states/<state>.png             one per estimated state: estimate, truth, +/-3 sigma
"""
_REPORT_UNLESS = "  report/          the figures below, unless --no-report:\n"
RUN_OUTPUTS = (
    "writes into the output folder (--out DIR):\n"
    + _COMMON_OUTPUTS
    + """\
  imu.parquet radar.parquet odometer.parquet baro.parquet log.json
                   the sensor logs (align.logs format; .csv with --log-format csv; DIR
                   itself is a LOGDIR for `vehiclesim align`)
  truth.parquet    truth of the IMU at every IMU time (lat, lon, h, v ENU, C_b^n quaternion,
                   slip columns)
  truth_physics.npz  with --save-physics-truth: every physics step (chassis, wheels, slip,
                   IMU point; numpy arrays), what a truth replay needs
"""
    + _REPORT_UNLESS
    + _REPORT_FILES.replace("\n  ", "\n    ").replace("  ", "    ", 1)
)
ALIGN_OUTPUTS = (
    "writes into the output folder (--out DIR; the sensor logs stay in LOGDIR):\n"
    + _COMMON_OUTPUTS
    + _REPORT_UNLESS
    + _REPORT_FILES.replace("\n  ", "\n    ").replace("  ", "    ", 1)
)
REPORT_OUTPUTS = "writes into --out DIR (overlaid runs, one line each):\n" + _REPORT_FILES
TOP_EPILOG = """\
Each command's --help lists the files it writes. Exit status: 0 an honest result, 1 the
run failed (summary.json says why), 2 bad input (one line naming the file and field),
130 Ctrl-C, 143 SIGTERM.
"""


# --- argument parsing ---------------------------------------------------------------
def _alignment_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("alignment options")
    g.add_argument(
        "--no-nhc",
        action="store_true",
        help="switch off the non-holonomic constraint (no lateral/vertical speed in m)",
    )
    g.add_argument(
        "--no-attitude-diff",
        action="store_true",
        help="switch off the SINS-minus-DR attitude difference measurement",
    )
    g.add_argument(
        "--aiding",
        choices=("radar", "odometer"),
        help="speed sensor the dead reckoning uses (default: the scenario's; radar is blind "
        "to wheel slip, the odometer is not)",
    )


def _output_options(p: argparse.ArgumentParser, out_help: str) -> None:
    g = p.add_argument_group("output options")
    g.add_argument("--out", type=Path, metavar="DIR", help=out_help)
    g.add_argument("--no-record", action="store_true", help="do not write recording.rrd")
    g.add_argument(
        "--no-progress", action="store_true", help="no progress line on stderr (results still)"
    )
    g.add_argument("--no-report", action="store_true", help="do not write report/*.png")


def build_parser() -> argparse.ArgumentParser:
    names = scenario_names()
    parser = argparse.ArgumentParser(
        prog="vehiclesim",
        description="Moving-base SINS alignment aided by Doppler radar, tested physics-in-the-"
        "loop: a PyBullet car on terrain is the ground truth, virtual sensors feed a "
        "26-state Kalman filter, everything streams to a Rerun recording.",
        epilog=TOP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser(
        "run",
        help="simulate a scenario and align live",
        description="Simulate SCENARIO (physics, sensors, filter in one loop) and write the "
        "results to --out.",
        epilog=RUN_OUTPUTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument(
        "scenario",
        metavar="SCENARIO",
        help=f"a scenario name ({', '.join(names) or 'none installed'}) or a path to a .toml file",
    )
    run.add_argument("--seed", type=int, help="random seed for sensor errors (default: scenario's)")
    run.add_argument(
        "--duration", type=float, metavar="S", help="simulated seconds (default: scenario's)"
    )
    run.add_argument("--ideal-sensors", action="store_true", help="every sensor error source off")
    run.add_argument(
        "--log-format", choices=("parquet", "csv"), default="parquet", help="sensor log files"
    )
    run.add_argument("--save-physics-truth", action="store_true", help="write truth_physics.npz")
    run.add_argument(
        "--one-process",
        action="store_true",
        help="step the physics in this process (default: a second one when there are two CPUs)",
    )
    _alignment_options(run)
    _output_options(run, "output folder (default: out/<scenario>)")

    align = sub.add_parser(
        "align",
        help="run the filter on recorded sensor logs",
        description="Run the same filter on the sensor logs of an earlier run (LOGDIR, the "
        "--out folder of `vehiclesim run`), without physics.",
        epilog=ALIGN_OUTPUTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    align.add_argument("logdir", type=Path, metavar="LOGDIR", help="folder of a previous run")
    _alignment_options(align)
    _output_options(align, "output folder (required; must differ from LOGDIR)")

    lst = sub.add_parser("list", help="list the scenarios with their descriptions")
    lst.add_argument("--long", action="store_true", help="full descriptions")

    rep = sub.add_parser(
        "report",
        help="figures from one or more run folders (overlaid)",
        description="Write PNG figures (misalignment error with the filter's 3 sigma, "
        "installation angles with truth, sensor errors) for the given run folders, overlaid "
        "and labelled by what differs between them (e.g. with/without constraint).",
        epilog=REPORT_OUTPUTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rep.add_argument("dirs", type=Path, nargs="+", metavar="DIR", help="run folders")
    rep.add_argument("--out", type=Path, metavar="DIR", required=True, help="folder for PNGs")
    add_campaign_parser(sub, f"scenario names ({', '.join(names)}) or .toml paths")
    return parser


def _alignment_overrides(args: argparse.Namespace) -> dict[str, object]:
    ov: dict[str, object] = {}
    if args.no_nhc:
        ov["alignment.use_nhc"] = False
    if args.no_attitude_diff:
        ov["alignment.use_attitude_difference"] = False
    if args.aiding:
        ov["alignment.aiding"] = args.aiding
    return ov


def _resolve_scenario_arg(value: str) -> str:
    names = scenario_names()
    if value in names or value.endswith(".toml") or Path(value).exists():
        return value
    raise UsageError(
        f"argument SCENARIO: unknown scenario {value!r}; choose one of "
        f"{', '.join(names) or '(none installed)'} or give a path to a .toml file"
    )


def _progress(args: argparse.Namespace) -> Progress | None:
    return None if args.no_progress else Progress()


def _finish(summary: Mapping[str, Any], out_dir: Path, args: argparse.Namespace) -> None:
    if not args.no_report and (out_dir / "alignment.csv").exists():
        from vehiclesim.output.report import make_report
        from vehiclesim.pipeline.physics_process import usable_cpus

        # the physics process has ended: the figures take every core
        make_report([out_dir], out_dir / "report", workers=usable_cpus())
    print(format_results(summary))
    print(f"\nresults in {out_dir}/")


def cmd_run(args: argparse.Namespace) -> int:
    scenario = load_scenario(_resolve_scenario_arg(args.scenario))
    overrides = _alignment_overrides(args)
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.ideal_sensors:
        overrides["sensors.ideal"] = True
    if overrides:
        scenario = with_overrides(scenario, **overrides)
    out_dir = args.out or Path("out") / scenario.name
    from vehiclesim.pipeline import run_scenario

    progress = _progress(args)
    try:
        summary = run_scenario(
            scenario,
            seed=scenario.seed,
            out_dir=out_dir,
            record=not args.no_record,
            progress=progress,
            save_physics_truth=args.save_physics_truth,
            sensor_logs=args.log_format,
            physics_process=False if args.one_process else None,
        )
    finally:
        if progress is not None:
            progress.close()
    _finish(summary, out_dir, args)
    return 0


def cmd_align(args: argparse.Namespace) -> int:
    if not args.logdir.is_dir():
        raise UsageError(f"argument LOGDIR: {args.logdir} is not a folder")
    if args.out is None:
        raise UsageError("argument --out: required for align (a folder other than LOGDIR)")
    if args.out.resolve() == args.logdir.resolve():
        raise UsageError("argument --out: must differ from LOGDIR (its results would be lost)")
    from vehiclesim.pipeline import align_log

    progress = _progress(args)
    try:
        summary = align_log(
            args.logdir,
            args.out,
            overrides=_alignment_overrides(args),
            record=not args.no_record,
            progress=progress,
        )
    finally:
        if progress is not None:
            progress.close()
    _finish(summary, args.out, args)
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    names = scenario_names()
    if not names:
        print("no scenarios installed")
        return 0
    width = max(len(n) for n in names)
    for name in names:
        try:
            sc = load_scenario(name)
            desc = sc.description.strip()
            if not args.long:
                desc = desc.split(". ")[0].rstrip(".") + "."
            desc = f"{sc.duration_s:g} s. {desc}"
        except ScenarioError as err:
            desc = f"(invalid: {str(err).splitlines()[-1].strip()})"
        text = textwrap.fill(
            desc, 100, initial_indent=name.ljust(width + 2), subsequent_indent=" " * (width + 2)
        )
        print(text)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    for d in args.dirs:
        if not (d / "alignment.csv").exists():
            raise UsageError(f"argument DIR: {d} has no alignment.csv (not a run folder)")
    from vehiclesim.output.report import make_report

    for p in make_report(list(args.dirs), args.out):
        print(p)
    return 0


COMMANDS = {
    "run": cmd_run,
    "align": cmd_align,
    "list": cmd_list,
    "report": cmd_report,
    "campaign": cmd_campaign,
}


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C: the sinks close, the recording stays readable."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _bad_input_errors() -> tuple[type[Exception], ...]:
    from align.aligner import ImuGapError
    from align.logs import LogFormatError
    from vehiclesim.output.folder import OutputFolderError
    from vehiclesim.pipeline.session import CoarseAlignmentError

    return (
        ScenarioError,
        UsageError,
        LogFormatError,
        OutputFolderError,
        CoarseAlignmentError,
        ImuGapError,
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, message printed)
        return int(exc.code or 0)
    t0 = time.monotonic()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run_command(args, t0)
    except BrokenPipeError:
        # the reader (head, less) went away: end quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_command(args: argparse.Namespace, t0: float) -> int:
    from vehiclesim.pipeline.run import RunFailed

    try:
        return COMMANDS[args.command](args)
    except _bad_input_errors() as err:
        print(f"vehiclesim {args.command}: error: {err}", file=sys.stderr)
        return 2
    except RunFailed as err:
        print(f"vehiclesim {args.command}: the run failed: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as err:
        how = "terminated" if isinstance(err, Terminated) else "interrupted"
        print(
            f"\nvehiclesim {args.command}: {how} after {time.monotonic() - t0:.1f} s",
            file=sys.stderr,
        )
        return 143 if isinstance(err, Terminated) else 130


if __name__ == "__main__":
    sys.exit(main())
