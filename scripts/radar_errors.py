"""The radar's error against the truth, single beam against Janus (issue 12 items 3, 4).

Drives the scenario once in PyBullet (default ``assets/scenarios/measure/radar-road.toml``:
a bumpy ISO class C road, a 5 % grade up and down, ice, wet and gravel patches), saves its
physics truth, and replays that truth through

- the radar of each geometry (axis, single, janus), once with its errors and once ideal
  (no noise, scale factor or fading: what the beam geometry alone does), and
- the whole pipeline (sensors and aligner) per geometry, to see what the filter did with
  the dropouts and the new errors.

Error = measured speed minus the speed along y_m at the radar's mounting point (what the
filter's model takes the radar to read). Prints, per geometry and stretch of road, the
error's mean, standard deviation and the share of invalid samples; the geometric error's
split into a scale-factor part (its regression on the speed over the whole drive: what
the filter's scale-factor state can take) and the rest, whose spectrum is compared with
the white noise the filter assumes (``noise_mps`` at the radar rate). Writes
``radar_errors.png`` (error over time with the stretches marked, and the spectra).

    .venv/bin/python scripts/radar_errors.py [--duration 60] [--out out/radar_errors]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vehiclesim.pipeline import run_scenario
from vehiclesim.scenario import Scenario, load_scenario, with_overrides
from vehiclesim.sensors.radar import VirtualRadar
from vehiclesim.sensors.radar_geometry import SURFACE_CODES
from vehiclesim.truth.truth_log import truth_log_from_npz, truth_rows

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "assets" / "scenarios" / "measure" / "radar-road.toml"
GEOMETRIES = ("axis", "single", "janus")


def _radar_series(sc: Scenario, npz: Path, geometry: str, ideal: bool) -> dict[str, np.ndarray]:
    s = with_overrides(sc, **{"sensors.radar.geometry": geometry})
    radar = VirtualRadar(s.sensors.radar, s.physics.rate_hz, np.random.default_rng(7), ideal, s)
    if geometry == "axis":
        from vehiclesim.sensors.radar import forward_speed_at

        out: dict[str, list] = {"t": [], "true": [], "measured": [], "valid": [], "surface": []}
        for row in truth_rows(truth_log_from_npz(npz)):
            m = radar.step(row)
            if m is not None:
                out["t"].append(m.t)
                out["true"].append(forward_speed_at(row, radar.r_m))
                out["measured"].append(m.speed)
                out["valid"].append(True)
                out["surface"].append(-1)
        return {k: np.array(v) for k, v in out.items()}
    for row in truth_rows(truth_log_from_npz(npz)):
        radar.step(row)
    return radar.samples()


def _distance(npz: Path, t: np.ndarray) -> np.ndarray:
    """Route distance of the rear axle (horizontal path length) at the times t."""
    log = truth_log_from_npz(npz).as_dict()
    tt, ve, vn = log["t"], log["v_e"], log["v_n"]
    v = np.hypot(ve, vn)
    s = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(tt))))
    return np.interp(t, tt, s)


def _stretches(sc: Scenario) -> list[tuple[str, float, float]]:
    """(name, s_start, s_end) of the road's stretches the report splits the error into."""
    out = []
    for g in sc.terrain.grades:
        out.append((f"grade {g.grade_percent:+g}%", g.s_start_m - 20.0, g.s_start_m + 20.0))
    for p in sc.terrain.patches:
        out.append((p.surface, p.s_start_m, p.s_end_m))
    return out


def _psd(e: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD (m^2/s^2/Hz) by Welch's method, Hann windows of 256 samples."""
    n = min(256, e.size)
    w = np.hanning(n)
    step = n // 2
    segs = [e[i : i + n] - e[i : i + n].mean() for i in range(0, e.size - n + 1, step)]
    spec = np.mean([np.abs(np.fft.rfft(s * w)) ** 2 for s in segs], axis=0)
    spec *= 2.0 / (rate * np.sum(w**2))
    return np.fft.rfftfreq(n, 1.0 / rate), spec


def _region_table(
    series: dict[str, dict[str, np.ndarray]], s_of: dict[str, np.ndarray], sc: Scenario, t0: float
) -> list[str]:
    lines = [
        f"{'geometry':<14}{'stretch':<14}{'mean m/s':>10}{'std m/s':>10}{'invalid':>9}{'n':>6}"
    ]
    for name, h in series.items():
        s = s_of[name]
        settled = h["t"] >= t0
        masks = [("whole", settled)]
        in_any = np.zeros_like(settled)
        for label, a, b in _stretches(sc):
            m = settled & (s >= a) & (s <= b)
            masks.append((label, m))
            in_any |= m
        masks.insert(1, ("plain road", settled & ~in_any))
        for label, m in masks:
            ok = m & h["valid"]
            e = (h["measured"] - h["true"])[ok]
            inv = 1.0 - h["valid"][m].mean() if m.any() else math.nan
            mean, std = (e.mean(), e.std()) if e.size else (math.nan, math.nan)
            lines.append(f"{name:<14}{label:<14}{mean:>10.4f}{std:>10.4f}{inv:>9.3f}{m.sum():>6d}")
    return lines


def _absorbed(h: dict[str, np.ndarray], t0: float, rate: float, noise_mps: float) -> list[str]:
    """The geometric error split into a scale factor (regression on the speed) and the
    rest; the rest's spectrum against the filter's white noise."""
    m = (h["t"] >= t0) & h["valid"]
    e, v = (h["measured"] - h["true"])[m], h["true"][m]
    k = float(e @ v / (v @ v))
    r = e - k * v
    f, p = _psd(r, rate)
    white = 2.0 * noise_mps**2 / rate  # one-sided PSD of the filter's assumed white noise
    low = f < 0.5
    return [
        f"  scale-factor part {k * 1e6:+.0f} ppm ({np.std(k * v):.4f} m/s of it); rest "
        f"RMS {np.sqrt(np.mean(r**2)):.4f} m/s, std {np.std(r):.4f} m/s",
        f"  rest PSD below 0.5 Hz {np.mean(p[low & (f > 0)]):.2e} m^2/s^2/Hz against the "
        f"filter's white {white:.2e} ({np.mean(p[low & (f > 0)]) / white:.2f}x); peak at "
        f"{f[np.argmax(p)]:.2f} Hz",
    ]


def _figure(series, s_of, sc: Scenario, t0: float, rate: float, path: Path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(11, 11))
    colours = {"single": "tab:red", "janus": "tab:blue", "axis": "tab:grey"}
    for name, h in series.items():
        g = name.split()[0]
        ok = h["valid"]
        e = np.where(ok, h["measured"] - h["true"], np.nan)
        ax = a1 if name.endswith("ideal") else a2
        ax.plot(h["t"], e, lw=0.6, color=colours[g], label=name)
        bad = ~ok
        if bad.any() and not name.endswith("ideal"):
            ax.plot(h["t"][bad], np.zeros(bad.sum()), "|", color=colours[g], ms=8)
        if h["t"][h["t"] >= t0].size > 300:
            m = (h["t"] >= t0) & ok
            f, p = _psd((h["measured"] - h["true"])[m], rate)
            if np.max(p) < 1e-12:  # Janus ideal: zero to rounding, nothing to draw
                continue
            a3.loglog(f[1:], p[1:], color=colours[g], lw=1.0, ls="-" if "ideal" in name else ":")
            a3.lines[-1].set_label(name)
    s_axis = s_of[next(iter(series))]
    t_axis = series[next(iter(series))]["t"]
    for label, a, b in _stretches(sc):
        ta, tb = np.interp([a, b], s_axis, t_axis)
        for ax in (a1, a2):
            ax.axvspan(ta, tb, color="0.85", zorder=0)
        a1.text(ta, a1.get_ylim()[1] if a1.lines else 0, label, fontsize=7, va="top")
    noise = sc.sensors.radar.noise_mps
    a3.axhline(2 * noise**2 / rate, color="k", lw=0.8, ls="--")
    a3.text(0.3, 2 * noise**2 / rate * 1.2, f"filter's white noise {noise} m/s", fontsize=8)
    a1.set_title("geometric error (ideal sensors: no noise, scale factor or fading)")
    a2.set_title("radar error with its noise, scale factor and returns (| invalid samples)")
    for ax in (a1, a2):
        ax.set_xlabel("t, s")
        ax.set_ylabel("measured - v_y at the radar, m/s")
        ax.legend(fontsize=8, loc="lower left")
    a3.set_title(f"error spectra after t = {t0:g} s (valid samples)")
    a3.set_xlabel("Hz")
    a3.set_ylabel("PSD, (m/s)^2/Hz")
    a3.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _filter_runs(sc: Scenario, npz: Path, out: Path) -> list[str]:
    lines = [
        f"{'geometry':<9}{'misalignment E/N/U arcmin':>28}{'dK est ppm':>12}{'sigma':>8}"
        f"{'invalid':>9}{'coasting':>10}"
    ]
    for g in GEOMETRIES:
        s = with_overrides(sc, **{"sensors.radar.geometry": g})
        folder = out / f"filter_{g}"
        summary = run_scenario(s, out_dir=folder, record=False, truth_replay=npz, sensor_logs=None)
        m = summary["misalignment_error_arcmin"]
        dk = summary["radar_scale_factor_ppm"]
        kinds = summary.get("sensor_fault_kinds", {})
        lines.append(
            f"{g:<9}{m['east']:>9.2f}{m['north']:>9.2f}{m['up']:>10.2f}"
            f"{dk['estimate']:>12.0f}{dk['sigma']:>8.0f}{kinds.get('speed_invalid', 0):>9d}"
            f"{kinds.get('speed_dropout', 0):>10d}"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default=str(DEFAULT))
    ap.add_argument(
        "--duration", type=float, default=60.0, help="s simulated (<= 60 keeps it cheap)"
    )
    ap.add_argument("--settled", type=float, default=12.0, help="s: statistics from here on")
    ap.add_argument("--out", default="out/radar_errors")
    args = ap.parse_args(argv)
    sc = with_overrides(load_scenario(args.scenario), duration_s=args.duration)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    axis = with_overrides(sc, **{"sensors.radar.geometry": "axis"})
    drive = out / "drive"
    run_scenario(axis, out_dir=drive, record=False, sensor_logs=None)
    npz = drive / "truth_physics.npz"
    t0 = min(args.settled, 0.5 * args.duration)
    rate = float(sc.sensors.radar.rate_hz)
    series: dict[str, dict[str, np.ndarray]] = {}
    for g in GEOMETRIES:
        for ideal in (True, False):
            if g == "axis" and ideal:
                continue
            series[f"{g}{' ideal' if ideal else ''}"] = _radar_series(sc, npz, g, ideal)
    s_of = {k: _distance(npz, h["t"]) for k, h in series.items()}
    lines = [f"{sc.name}: {args.duration:g} s, statistics from t = {t0:g} s", ""]
    lines += _region_table(series, s_of, sc, t0)
    for g in ("single", "janus"):
        lines += ["", f"{g}, geometric error (ideal sensors):"]
        lines += _absorbed(series[f"{g} ideal"], t0, rate, sc.sensors.radar.noise_mps)
    surfaces = series["single"]["surface"]
    lines += [
        "",
        "surfaces under the single beam's footprint (samples): "
        + ", ".join(
            f"{SURFACE_CODES[c]} {int((surfaces == c).sum())}"
            for c in range(len(SURFACE_CODES))
            if (surfaces == c).any()
        ),
    ]
    lines += ["", "the filter on the same drive (truth replay), per geometry:"]
    lines += _filter_runs(sc, npz, out)
    _figure(series, s_of, sc, t0, rate, out / "radar_errors.png")
    text = "\n".join(lines)
    print(text)
    (out / "radar_errors.txt").write_text(text + "\n")
    (out / "radar_errors.json").write_text(json.dumps({"lines": lines}, indent=1))
    print(f"\nwrote {out / 'radar_errors.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
