"""Throughput of the navigation + filter path: Aligner.on_imu on a realistic 600 s stream.

The stream is a live run of an analytic sinusoidal drive (weaving, pitching, rolling,
changing speed; vehiclesim.truth.analytic) through the virtual sensors (IMU 200 Hz, radar
50 Hz, baro 10 Hz), written once as a sensor log and read back, so every run times the
same messages. Prints samples/s and microseconds per IMU sample for a clean run, then the
split (filter predict, filter update, the per-sample path) from a second, instrumented
run (the timers add a little; the clean run is the number that counts). The machine is
shared: the load average is printed with the numbers.

Usage: .venv/bin/python scripts/bench_align.py [--duration 600] [--log DIR] [--regen]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from align.aligner import Aligner
from align.aligner_config import AlignerConfig
from align.logs import read_sensor_log
from align.messages import BaroSample, ImuSample, SpeedSample
from align.strapdown import NavState


def make_log(directory: Path, duration_s: float) -> None:
    """A live run of the sinusoidal analytic drive, sensor log only (no recording)."""
    from vehiclesim.pipeline import run_scenario
    from vehiclesim.scenario import load_scenario, with_overrides
    from vehiclesim.truth.analytic import sinusoidal

    sc = with_overrides(load_scenario("smoke"), duration_s=duration_s)
    source = sinusoidal().states(duration_s, sc.physics.rate_hz)
    run_scenario(
        sc, out_dir=directory, record=False, chassis_source=source, save_physics_truth=False
    )


def load_stream(directory: Path) -> tuple[list, AlignerConfig, NavState]:
    from align.logs import nav_from_dict
    from vehiclesim.pipeline import config_from_log

    messages, meta, _ = read_sensor_log(directory)
    config = config_from_log(meta, {})
    msgs = [m for m in messages if not isinstance(m, SpeedSample) or m.source == config.aiding]
    return msgs, config, nav_from_dict(meta["initial_nav"])


def feed(aligner: Aligner, msgs: list) -> float:
    """Feed every message; returns the wall time, s."""
    on_imu, on_speed, on_baro = aligner.on_imu, aligner.on_speed, aligner.on_baro
    t0 = time.perf_counter()
    for m in msgs:
        if type(m) is ImuSample:
            on_imu(m)
        elif type(m) is SpeedSample:
            on_speed(m)
        elif type(m) is BaroSample:
            on_baro(m)
    return time.perf_counter() - t0


def _timed_method(obj: object, name: str) -> list[float]:
    """Replace a bound method of ``obj`` by a timed one; returns [seconds, calls]."""
    fn = getattr(obj, name)
    acc = [0.0, 0]

    def timed(*args: object) -> object:
        t0 = time.perf_counter()
        out = fn(*args)
        acc[0] += time.perf_counter() - t0
        acc[1] += 1
        return out

    setattr(obj, name, timed)
    return acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0, help="stream length, s")
    ap.add_argument("--log", type=Path, default=None, help="sensor log folder (cache)")
    ap.add_argument("--regen", action="store_true", help="rewrite the cached log")
    ap.add_argument("--repeat", type=int, default=1, help="clean runs (best is shown)")
    args = ap.parse_args()
    log = args.log or Path(f"/tmp/bench_align_log_{int(args.duration)}s")
    if args.regen or not (log / "log.json").exists():
        print(f"writing the stream to {log} ...", flush=True)
        make_log(log, args.duration)
    msgs, config, nav0 = load_stream(log)
    n_imu = sum(type(m) is ImuSample for m in msgs)
    print(
        f"stream: {n_imu} IMU samples, {len(msgs)} messages, update_rate_hz = "
        f"{config.update_rate_hz}; load average {os.getloadavg()[0]:.2f} on "
        f"{os.cpu_count()} cores"
    )

    feed(Aligner(config, nav0), msgs[: min(len(msgs), 4000)])  # warm-up (JIT, caches)
    best = min(feed(Aligner(config, nav0), msgs) for _ in range(max(1, args.repeat)))
    us = best / n_imu * 1e6
    print(f"clean run      {n_imu / best:10.0f} IMU samples/s  {us:7.2f} us/sample")

    al = Aligner(config, nav0)
    filt = {name: _timed_method(al, name) for name in ("_predict", "_update")}
    total = feed(al, msgs)
    print(
        f"instrumented   {n_imu / total:10.0f} IMU samples/s  "
        f"{total / n_imu * 1e6:7.2f} us/sample; per IMU sample:"
    )
    for name, acc in filt.items():
        print(
            f"  {name.strip('_'):12s} {acc[0] / n_imu * 1e6:7.2f} us  ({acc[1]} calls, "
            f"{acc[0] / max(acc[1], 1) * 1e6:.0f} us per call)"
        )
    rest = total - sum(acc[0] for acc in filt.values())
    print(
        f"  {'per sample':12s} {rest / n_imu * 1e6:7.2f} us (checks, fused SINS + DR + "
        "accumulation kernel, speed/baro messages, timers)"
    )
    est = al.estimate()
    print(f"final: rejected {est.rejected}, dK {est.dK:.3e}, alpha {est.alpha}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
