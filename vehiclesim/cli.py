"""The ``vehiclesim`` command: run scenarios, re-align recorded logs, list, report.

Heavy modules (the runner, PyBullet, rerun, matplotlib) are imported inside the
subcommands, so ``vehiclesim list`` and ``--help`` answer at once.
Exit status: 0 success; 1 a run failed (no honest result: its summary says
"status": "failed" and why); 2 bad input (arguments, a malformed scenario or sensor log, an
output folder it must not write into), one line naming the file and field, no traceback;
130 interrupted by Ctrl-C, 143 by SIGTERM (the recording written so far stays readable).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import textwrap
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from vehiclesim.scenario import ScenarioError, load_scenario, scenario_names, with_overrides

OUTPUTS = """\
output folder (--out DIR):
  summary.json     final results: misalignment error and filter sigma (arcmin, E/N/U),
                   installation angles estimate/sigma/truth, rejected updates, flags, timing
  alignment.csv    the filter's history at its update rate (error, sigma, estimates, truth)
  recording.rrd    Rerun recording streamed as the run goes (open with: rerun recording.rrd);
                   readable even if the run was killed
  imu.csv radar.csv odometer.csv baro.csv log.json
                   the sensor logs (align.logs format; DIR itself is a LOGDIR for
                   `vehiclesim align`)
  truth.csv        truth of the IMU at every IMU time (lat, lon, h, v ENU, C_b^n quaternion,
                   slip columns)
  truth_physics.npz  every physics step: chassis, wheels, slip, IMU point (numpy arrays)
  report/*.png     figures: misalignment error, installation angles, sensor errors
"""


class UsageError(Exception):
    """A bad command-line value: printed without traceback, exit status 2."""


# --- progress and results ---------------------------------------------------------
class Progress:
    """Progress line on a stream (stderr): simulated time, real-time factor, current
    misalignment error. The runner calls it every step; it draws at most every
    ``interval_s`` of wall time, so it costs a comparison per call. On a terminal it
    redraws one line; otherwise (a log file, CI) it prints a line every ``log_interval_s``."""

    def __init__(
        self, stream: TextIO | None = None, interval_s: float = 0.25, log_interval_s: float = 10.0
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else log_interval_s
        self._next = 0.0
        self._drawn = False

    def __call__(
        self,
        t: float,
        duration: float,
        wall_elapsed: float,
        err_arcmin: Sequence[float] | None = None,
    ) -> None:
        if wall_elapsed < self._next and t < duration:
            return
        self._next = wall_elapsed + self.interval_s
        line = format_progress(t, duration, wall_elapsed, err_arcmin)
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """End the progress line (call once the run is over)."""
        if self._drawn and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        self._drawn = False


def format_progress(
    t: float,
    duration: float,
    wall_elapsed: float,
    err_arcmin: Sequence[float] | None,
    width: int = 24,
) -> str:
    """One progress line: bar, simulated time (s), real-time factor, error (arcmin)."""
    frac = min(max(t / duration, 0.0), 1.0) if duration > 0 else 1.0
    filled = round(frac * width)
    rtf = f"{t / wall_elapsed:6.1f}x real time" if wall_elapsed > 0 else "      - real time"
    line = f"[{'#' * filled}{'.' * (width - filled)}] {t:7.1f}/{duration:.0f} s {rtf}"
    if err_arcmin is not None:
        e, n, u = (float(x) for x in err_arcmin)
        line += f"  error E {e:+7.2f}' N {n:+7.2f}' U {u:+7.2f}'"
    return line


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return "-" if not math.isfinite(x) else f"{x:.{digits}f}"
    return str(x)


def format_results(summary: Mapping[str, Any], misfit_warn_s: float = 5.0) -> str:
    """The final results table (plain text, aligned columns) from a summary dict, then the
    rejections and faults, and the filter's health: a warning per measurement whose test
    ratio (NIS / gate) stayed above 1 for longer than ``misfit_warn_s`` seconds, otherwise
    one line with the largest test ratios and the mean vibration metrics."""
    rows: list[tuple[str, str, str, str]] = [("quantity", "E / x", "N / y", "U / z")]

    def add(name: str, d: Mapping[str, Any] | None, keys: Sequence[str]) -> None:
        if d:
            vals = [_fmt(d.get(k)) for k in keys]
            rows.append((name, vals[0], vals[1], vals[2]))

    enu, xyz = ("east", "north", "up"), ("x", "y", "z")
    add("misalignment error [arcmin]", summary.get("misalignment_error_arcmin"), enu)
    add("filter 1 sigma [arcmin]", summary.get("misalignment_sigma_arcmin"), enu)
    add("steady-state std [arcmin]", summary.get("misalignment_steady_state_std_arcmin"), enu)
    add("inside 3 sigma [fraction]", summary.get("misalignment_within_3sigma_fraction"), enu)
    inst = summary.get("installation_angle_arcmin") or {}
    add("installation estimate [arcmin]", inst.get("estimate"), xyz)
    add("installation sigma [arcmin]", inst.get("sigma"), xyz)
    add("installation truth [arcmin]", inst.get("truth"), xyz)
    for key, label in (("gyro_drift_deg_per_h", "gyro drift"), ("accel_bias_ug", "accel bias")):
        unit = "deg/h" if key.startswith("gyro") else "ug"
        d = summary.get(key) or {}
        add(f"{label} estimate [{unit}]", d.get("estimate"), xyz)
        add(f"{label} truth [{unit}]", d.get("truth"), xyz)
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [
        "  ".join(
            (c.ljust(widths[i]) if i == 0 else c.rjust(widths[i])) for i, c in enumerate(r)
        ).rstrip()
        for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    head = [
        (
            f"scenario {summary.get('scenario')}  seed {summary.get('seed')}  "
            f"aiding {summary.get('aiding') or '-'}"
        ),
        (
            f"simulated {_fmt(summary.get('sim_time_s'), 1)} s in "
            f"{_fmt(summary.get('wall_time_s'), 1)} s wall "
            f"({_fmt(summary.get('real_time_factor'), 1)}x real time)"
        ),
    ]
    rej = summary.get("rejected_updates") or {}
    kinds = summary.get("sensor_fault_kinds") or {}
    tail = [
        "rejected updates: "
        + (", ".join(f"{k} {v}" for k, v in rej.items()) if rej else "none")
        + f"; sensor faults: {summary.get('sensor_faults', 0)}"
        + (f" ({', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))})" if kinds else "")
    ]
    defects = log_defects(summary.get("log_issues") or [])
    if defects:
        tail.append("log defects survived: " + "; ".join(defects))
    tail += state_lines(summary.get("states") or {})
    health = summary.get("health") or {}
    ratios = health.get("test_ratio") or {}
    labels = {
        "attitude": "attitude difference",
        "velocity": "velocity difference",
        "nhc": "constraint",
        "baro": "baro",
    }
    misfits = [
        f"{labels.get(name, name)} test ratio above 1 for {r['longest_over_1_s']:.1f} s from "
        f"t = {r['longest_over_1_from_s']:.1f} s: the model does not fit the data there"
        for name, r in ratios.items()
        if r.get("longest_over_1_s", 0.0) > misfit_warn_s
        and r.get("longest_over_1_from_s") is not None
    ]
    if misfits:
        tail += misfits
    elif ratios:
        vib = health.get("vibration") or {}

        def mean(key: str, scale: float) -> str:
            v = (vib.get(key) or {}).get("mean")
            return "-" if v is None else f"{v * scale:.3g}"

        tail.append(
            "health: test ratio max "
            + ", ".join(f"{labels.get(k, k)} {_fmt(r.get('max'), 2)}" for k, r in ratios.items())
            + f" (none above 1 for over {misfit_warn_s:g} s); vibration mean: HF angle "
            f"{mean('hf_delta_angle_rad', 1e6)} urad, HF velocity "
            f"{mean('hf_delta_velocity_mps', 1e3)} mm/s, coning "
            f"{mean('coning_rad2', 1e12)} urad^2"
        )
    return "\n".join(head + [""] + lines + [""] + tail)


def state_lines(states: Mapping[str, Any]) -> list[str]:
    """Which states the table's zeros do not estimate, and which left their 3 sigma."""
    lines = []
    for status in ("not estimated", "unobserved"):
        names = [k for k, v in states.items() if v.get("status") == status]
        if names:
            lines.append(f"{status} (the estimate says nothing): {', '.join(names)}")
    for k, v in states.items():
        if v.get("warning"):
            lines.append(
                f"warning: {k} outside its 3 sigma for {v['longest_outside_3sigma_s']:.0f} s "
                f"from t = {v['longest_outside_from_s']:.1f} s (error over sigma at the end "
                f"{_fmt(v.get('error_over_sigma'), 2)})"
            )
    return lines


def log_defects(issues: Sequence[str]) -> list[str]:
    """``file:line: kind: detail`` issue lines counted by file and kind, e.g.
    ``imu.csv: nan 3, gap 1``."""
    counts: dict[str, dict[str, int]] = {}
    for issue in issues:
        where, _, rest = issue.partition(": ")
        kind = rest.partition(":")[0]
        per_file = counts.setdefault(where.split(":")[0], {})
        per_file[kind] = per_file.get(kind, 0) + 1
    return [
        f"{f}: " + ", ".join(f"{k} {n}" for k, n in kinds.items()) for f, kinds in counts.items()
    ]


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
        "25-state Kalman filter, everything streams to a Rerun recording.",
        epilog=OUTPUTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser(
        "run",
        help="simulate a scenario and align live",
        description="Simulate SCENARIO (physics, sensors, filter in one loop) and write the "
        "results to --out.",
        epilog=OUTPUTS,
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
    _alignment_options(run)
    _output_options(run, "output folder (default: out/<scenario>)")

    align = sub.add_parser(
        "align",
        help="run the filter on recorded sensor logs",
        description="Run the same filter on the sensor logs of an earlier run (LOGDIR, the "
        "--out folder of `vehiclesim run`), without physics.",
        epilog=OUTPUTS,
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
    )
    rep.add_argument("dirs", type=Path, nargs="+", metavar="DIR", help="run folders")
    rep.add_argument("--out", type=Path, metavar="DIR", required=True, help="folder for PNGs")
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

        make_report([out_dir], out_dir / "report")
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


COMMANDS = {"run": cmd_run, "align": cmd_align, "list": cmd_list, "report": cmd_report}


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
