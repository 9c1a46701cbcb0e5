"""What a run prints: the progress line while it goes and the results table at the end.

Plain text for a terminal or a log file; numbers in the units of the summary's keys.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

RATE_WINDOW_S = 5.0  # wall seconds over which the real-time factor is measured


class Progress:
    """Progress line on a stream (stderr): simulated time, real-time factor, current
    misalignment error. The pipeline calls it at every estimate; it draws at most every
    ``interval_s`` of wall time, so it costs a comparison per call. On a terminal it
    redraws one line; otherwise (a log file, CI) it prints a line every ``log_interval_s``.
    The real-time factor is the simulated over the wall time of the last
    :data:`RATE_WINDOW_S` (since the previous line at least): the set-up before the first
    step does not drag it down, and "-" until a draw has a predecessor."""

    def __init__(
        self, stream: TextIO | None = None, interval_s: float = 0.25, log_interval_s: float = 10.0
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else log_interval_s
        self._next = 0.0
        self._drawn = False
        self._draws: deque[tuple[float, float]] = deque()  # (wall s, simulated s)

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
        draws = self._draws
        while len(draws) > 1 and wall_elapsed - draws[1][0] >= RATE_WINDOW_S:
            draws.popleft()
        rate = None
        if draws and wall_elapsed > draws[0][0]:
            rate = (t - draws[0][1]) / (wall_elapsed - draws[0][0])
        draws.append((wall_elapsed, t))
        line = format_progress(t, duration, wall_elapsed, err_arcmin, rate=rate)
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
    rate: float | None = None,
) -> str:
    """One progress line: bar, simulated time (s), real-time factor ``rate`` (simulated
    over wall seconds, "-" if None), error (arcmin)."""
    frac = min(max(t / duration, 0.0), 1.0) if duration > 0 else 1.0
    filled = round(frac * width)
    rtf = f"{rate:6.1f}x real time" if rate is not None else "      - real time"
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

    states = summary.get("states") or {}

    def add_estimates(name: str, d: Mapping[str, Any] | None, prefix: str) -> None:
        """Estimate cells marked with their state's verdict (see MARKS)."""
        if d:
            rows.append(
                (name, *(_fmt(d.get(k)) + state_mark(states.get(f"{prefix}_{k}")) for k in xyz))
            )

    enu, xyz = ("east", "north", "up"), ("x", "y", "z")
    add("misalignment error [arcmin]", summary.get("misalignment_error_arcmin"), enu)
    add("filter 1 sigma [arcmin]", summary.get("misalignment_sigma_arcmin"), enu)
    add("steady-state std [arcmin]", summary.get("misalignment_steady_state_std_arcmin"), enu)
    add("inside 3 sigma [fraction]", summary.get("misalignment_within_3sigma_fraction"), enu)
    for key, label, unit, prefix in (
        ("installation_angle_arcmin", "installation", "arcmin", "installation"),
        ("gyro_drift_deg_per_h", "gyro drift", "deg/h", "gyro_drift"),
        ("accel_bias_ug", "accel bias", "ug", "accel_bias"),
    ):
        d = summary.get(key) or {}
        add_estimates(f"{label} estimate [{unit}]", d.get("estimate"), prefix)
        add(f"{label} sigma [{unit}]", d.get("sigma"), xyz)
        add(f"{label} truth [{unit}]", d.get("truth"), xyz)
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [
        "  ".join(
            (c.ljust(widths[i]) if i == 0 else c.rjust(widths[i])) for i, c in enumerate(r)
        ).rstrip()
        for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    replay = str(summary.get("source") or "").startswith("log")
    head = [
        (
            f"scenario {summary.get('scenario')}  seed {summary.get('seed')}  "
            f"aiding {summary.get('aiding') or '-'}"
        ),
        (
            f"{'aligned a log of' if replay else 'simulated'} "
            f"{_fmt(summary.get('sim_time_s'), 1)} s in "
            f"{_fmt(summary.get('wall_time_s'), 1)} s wall "
            f"({_fmt(summary.get('real_time_factor'), 1)}x real time)"
        ),
    ]
    sf = summary.get("radar_scale_factor_ppm") or {}
    aiding = summary.get("aiding") or "radar"
    if sf:
        mark = state_mark(states.get(f"{aiding}_scale_factor"))
        lines.append(
            f"{aiding} scale factor [ppm]: estimate {_fmt(sf.get('estimate'), 0)}{mark}, "
            f"sigma {_fmt(sf.get('sigma'), 0)}, truth {_fmt(sf.get('truth'), 0)}"
        )
    if states:
        lines.append(MARKS_LEGEND)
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


MARKS = {"outside": " OUT", "unobserved": " unobs", "not estimated": " n/e"}
MARKS_LEGEND = (
    "marks: OUT = more than 3 sigma from the truth (at the end, or for over 30 s);\n"
    "       unobs = unobserved (sigma still near its prior: the value says nothing);\n"
    "       n/e = not estimated (the filter never updates it)"
)


def state_mark(state: Mapping[str, Any] | None) -> str:
    """The mark after an estimate in the results table ("" for a state to trust)."""
    if not state:
        return ""
    status = state.get("status")
    if status in MARKS:
        return MARKS[status]
    ratio = state.get("error_over_sigma")
    if state.get("warning") or (ratio is not None and abs(ratio) > 3.0):
        return MARKS["outside"]
    return ""


def state_lines(states: Mapping[str, Any]) -> list[str]:
    """Which states the table's zeros do not estimate, and which left their 3 sigma."""
    lines = []
    for status in ("not estimated", "unobserved"):
        names = [k for k, v in states.items() if v.get("status") == status]
        if names:
            lines.append(f"{status} (the estimate says nothing): {', '.join(names)}")
    for k, v in states.items():
        if v.get("warning"):
            line = (
                f"warning: {k} outside its 3 sigma for {v['longest_outside_3sigma_s']:.0f} s "
                f"from t = {v['longest_outside_from_s']:.1f} s (error over sigma at the end "
                f"{_fmt(v.get('error_over_sigma'), 2)})"
            )
            if v.get("status") == "unobserved":  # the filter's sigma is still its prior's
                line += ": unobserved, so the truth itself lies beyond 3 sigma of the prior"
            lines.append(line)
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
