"""Speed and footprint of the pipeline, each figure the median of repeated runs.

    .venv/bin/python scripts/bench.py [SCENARIO] [--duration 600] [--repeats 3]
        [--campaign-seeds 8 --campaign-duration 60 --campaign-variants full]
        [--campaign-repeats 2]
        [--skip pyins,campaign,...]

For one scenario (trajectory2, 600 s by default) it prints, as rates: the live pipeline's
real-time factor with the recording on and off (the command line's defaults otherwise:
Parquet sensor logs, no physics-rate truth); physics alone (PyBullet, tyres, driver);
truth and sensors alone (truth builder and virtual sensors on the saved chassis motion);
navigation and filter alone on the exported sensor log (IMU samples/s through the SINS,
the DR and the Kalman prediction, and updates/s); the replay from saved truth (what a
campaign trial costs: no recording, no sensor logs); peak memory of each; bytes written
per run; a campaign's trials per minute with 1 and 2 local workers and on a 2-worker
local Dask cluster, and the steady rate: workers over a trial's own wall time (what a sweep
of hundreds of trials runs at; a short campaign also pays the start and the figures). On
the same exported log
it runs the independent pyins (PyPI ``python-ins``, installed by this script into
``--pyins-dir``, never into the project): its strapdown integrator and its feedback
filter with a body-velocity measurement, and prints our rate over theirs. Of a live run
whose physics has its own process it prints that process's CPU against the run's wall
(near 100 %: the run waits for the physics) and against the physics stepped alone.

The items run in rounds (each once per round, ``--repeats`` rounds; the campaigns
``--campaign-repeats``), so a drift of the machine's speed moves them alike. Every
measurement runs in a fresh process (peak memory is that process's plus its largest
child's, CPU time both's: a live run steps its physics in a second process when it has
two CPUs), wall and CPU time both: on a shared machine CPU time is the steadier figure;
the ratios, all measured in the same run and in wall time, are what to compare between
machines: each is the median of the rounds' own ratios (a round's items run one after the
other), printed with their range. The load average is printed with the numbers.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import inspect
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ITEMS = ("physics", "live_rec", "live_norec", "truth_sensors", "replay", "nav", "pyins")
PYINS_REQUIREMENT = "python-ins==1.0.1"


# --- the measurements, each run in its own process (--one ITEM) ---------------------------


def _scenario(args: argparse.Namespace) -> Any:
    from vehiclesim.scenario import load_scenario, with_overrides

    return with_overrides(load_scenario(args.scenario), duration_s=args.duration)


def _run_options(**options: Any) -> dict[str, Any]:
    """The options this tree's run_scenario knows (an older tree lacks sensor_logs: its
    runs then write what they always wrote, CSV logs and the physics truth)."""
    from vehiclesim.pipeline import run_scenario

    known = inspect.signature(run_scenario).parameters
    return {k: v for k, v in options.items() if k in known}


def _physics(args: argparse.Namespace) -> dict[str, Any]:
    i0 = time.process_time()
    from vehiclesim.physics.simulation import PhysicsSim

    import_cpu = time.process_time() - i0  # a live run's physics process pays it too
    sc = _scenario(args)
    t0, c0 = time.perf_counter(), time.process_time()
    sim = PhysicsSim(sc, sc.seed)  # its start-up counted, as in a live run
    sim.settle()
    n = round(sc.duration_s / sim.dt)
    for _ in range(n):
        sim.step()
    out = {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0, "steps": n}
    out["import_cpu"] = import_cpu
    sim.close()
    return out


def _live(args: argparse.Namespace, record: bool) -> dict[str, Any]:
    from vehiclesim.pipeline import run_scenario

    sc = _scenario(args)
    out = args.work / ("live_rec" if record else "live_norec")
    opts = _run_options(record=record, save_physics_truth=False, sensor_logs="parquet")
    t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
    run_scenario(sc, out_dir=out, **opts)
    # CPU of both processes where the physics ran in its own (reaped by the run's end)
    physics_cpu = _children_cpu() - k0
    cpu = time.process_time() - c0 + physics_cpu
    res = {"wall": time.perf_counter() - t0, "cpu": cpu, "physics_cpu": physics_cpu}
    res["bytes"] = {f.name: f.stat().st_size for f in out.rglob("*") if f.is_file()}
    return res


def _children_cpu() -> float:
    """User + system CPU seconds of this process's finished children."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _export(args: argparse.Namespace) -> dict[str, Any]:
    """One live run that keeps everything the other measurements replay: the physics
    truth and a CSV sensor log (the format every tree reads)."""
    from vehiclesim.pipeline import run_scenario

    out = args.work / "export"
    opts = _run_options(record=False, save_physics_truth=True, sensor_logs="csv")
    t0 = time.perf_counter()
    run_scenario(_scenario(args), out_dir=out, **opts)
    res: dict[str, Any] = {"wall": time.perf_counter() - t0}
    res["bytes"] = {f.name: f.stat().st_size for f in out.rglob("*") if f.is_file()}
    return res


def _truth_sensors(args: argparse.Namespace) -> dict[str, Any]:
    """The truth builder and the sensors on the saved chassis motion, in blocks of
    chassis states made (untimed) from ``truth_physics.npz``."""
    import numpy as np

    from align.rotations import rotation_matrix_from_quat
    from vehiclesim.sensors.suite import SensorSuite
    from vehiclesim.truth.builder import TruthBuilder
    from vehiclesim.truth.truth_log import truth_log_from_npz
    from vehiclesim.truth.types import ChassisState, WheelState

    sc = _scenario(args)
    log = truth_log_from_npz(args.work / "export" / "truth_physics.npz")
    builder, suite = TruthBuilder(sc), SensorSuite(sc, 1)

    def cols(*names: str) -> np.ndarray:
        return np.stack([log[n] for n in names], axis=1)

    q = cols("q_w", "q_x", "q_y", "q_z")
    v, w = cols("v_e", "v_n", "v_u"), cols("omega_x", "omega_y", "omega_z")
    wheel = {
        p: cols(*(f"{p}_{x}" for x in ("fl", "fr", "rl", "rr")))
        for p in ("wheel_omega", "load", "contact", "slip_ratio", "slip_angle", "steer")
    }
    t, zero = log["t"], np.zeros(3)
    wall = cpu = 0.0
    block = 10_000
    for s in range(0, len(log), block):
        states = [
            ChassisState(
                float(t[i]),
                zero,
                v[i],
                rotation_matrix_from_quat(q[i]),
                w[i],
                WheelState(
                    wheel["wheel_omega"][i],
                    wheel["load"][i],
                    wheel["contact"][i] > 0.5,
                    wheel["slip_ratio"][i],
                    wheel["slip_angle"][i],
                    wheel["steer"][i],
                ),
            )
            for i in range(s, min(s + block, len(log)))
        ]
        t0, c0 = time.perf_counter(), time.process_time()
        for st in states:
            suite.step(st, builder.step(st))
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    return {"wall": wall, "cpu": cpu, "steps": len(log)}


def _replay(args: argparse.Namespace) -> dict[str, Any]:
    from vehiclesim.pipeline import run_scenario

    sc = _scenario(args)
    opts = _run_options(record=False, sensor_logs=None)
    npz = args.work / "export" / "truth_physics.npz"
    t0, c0 = time.perf_counter(), time.process_time()
    run_scenario(sc, seed=sc.seed + 1, out_dir=args.work / "replay", truth_replay=npz, **opts)
    return {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}


def _nav(args: argparse.Namespace) -> dict[str, Any]:
    """Aligner.on_imu / on_speed / on_baro on the exported log's messages."""
    from align.aligner import Aligner
    from align.logs import nav_from_dict, read_sensor_log
    from align.messages import BaroSample, ImuSample, SpeedSample
    from vehiclesim.pipeline import config_from_log

    messages, meta, _ = read_sensor_log(args.work / "export")
    config = config_from_log(meta, {})
    msgs = [m for m in messages if not isinstance(m, SpeedSample) or m.source == config.aiding]
    nav0 = nav_from_dict(meta["initial_nav"])
    msgs = [m for m in msgs if m.t > nav0.t]

    def feed(al: Aligner, ms: list) -> tuple[float, float]:
        on = {ImuSample: al.on_imu, SpeedSample: al.on_speed, BaroSample: al.on_baro}
        t0, c0 = time.perf_counter(), time.process_time()
        for m in ms:
            on[type(m)](m)
        return time.perf_counter() - t0, time.process_time() - c0

    feed(Aligner(config, nav0), msgs[:4000])  # warm-up
    al = Aligner(config, nav0)
    calls = [0]
    update = al._update

    def counted(*a: Any) -> Any:
        calls[0] += 1
        return update(*a)

    al._update = counted  # type: ignore[method-assign]
    wall, cpu = feed(al, msgs)
    n_imu = sum(type(m) is ImuSample for m in msgs)
    # the same messages with the IMU samples in runs of arrays, as a replay's blocks hand
    # them on (Aligner.on_imu_run); the arrays made before the clock
    with_aiding = "aiding" in inspect.signature(Aligner.on_imu_run).parameters
    runs = _imu_runs(msgs, with_aiding)
    _feed_runs(Aligner(config, nav0), runs[: 20 if with_aiding else 1000])  # warm-up
    runs_wall, runs_cpu = _feed_runs(Aligner(config, nav0), runs)
    return {
        "wall": wall,
        "cpu": cpu,
        "imu": n_imu,
        "updates": calls[0],
        "runs_wall": runs_wall,
        "runs_cpu": runs_cpu,
    }


def _imu_runs(msgs: list[Any], with_aiding: bool) -> list[Any]:
    """The messages with each run of IMU samples as one ``(t, dtheta_b, dv_b)`` tuple of
    arrays: ``with_aiding``, runs of 1,000 samples with the speed and barometer messages
    before each sample as a fourth item (what ``Aligner.on_imu_run`` takes from a tree
    that has its ``aiding``); else the runs between two other messages."""
    import numpy as np

    from align.messages import ImuSample

    out: list[Any] = []
    run: list[Any] = []
    before: list[Any] = []
    aiding: list[Any] = []

    def flush() -> None:
        t, dtheta, dv = ([getattr(s, f) for s in run] for f in ("t", "dtheta_b", "dv_b"))
        item = (np.array(t), np.array(dtheta), np.array(dv))
        out.append((*item, list(aiding)) if with_aiding else item)
        run.clear()
        aiding.clear()

    for m in [*msgs, None]:
        if type(m) is ImuSample:
            run.append(m)
            aiding.append(before)
            before = []
            if with_aiding and len(run) == 1000:
                flush()
            continue
        if run and not (with_aiding and m is not None):
            flush()
        if m is not None:
            (before if with_aiding else out).append(m)
    out += before  # messages after the last sample
    return out


def _feed_runs(al: Any, items: list[Any]) -> tuple[float, float]:
    """``Aligner.on_imu_run`` on the runs of :func:`_imu_runs`, ``on_speed`` / ``on_baro``
    on the rest; (wall, CPU) s."""
    from align.messages import SpeedSample

    t0, c0 = time.perf_counter(), time.process_time()
    for item in items:
        if type(item) is tuple:
            al.on_imu_run(*item)
        elif type(item) is SpeedSample:
            al.on_speed(item)
        else:
            al.on_baro(item)
    return time.perf_counter() - t0, time.process_time() - c0


def _pyins(args: argparse.Namespace) -> dict[str, Any]:
    """pyins on the exported log: increments (our RFU b and ENU n turned into its FRD
    and NED), its strapdown Integrator, and run_feedback_filter with the radar speed as
    a body velocity (VX = speed, VY = VZ = 0) at the filter's update times."""
    sys.path.append(str(args.pyins_dir))  # after the project's: its numpy stays ours
    import numpy as np
    import pandas as pd
    from pyins import filters, measurements, strapdown, transform

    from align.logs import nav_from_dict, read_sensor_log
    from align.messages import ImuSample, SpeedSample
    from vehiclesim.pipeline import config_from_log

    messages, meta, _ = read_sensor_log(args.work / "export")
    config = config_from_log(meta, {})
    nav0 = nav_from_dict(meta["initial_nav"])
    t_end = nav0.t + args.pyins_duration
    messages = [m for m in messages if m.t <= t_end]
    imu = [m for m in messages if type(m) is ImuSample and m.t > nav0.t]
    t = np.array([m.t for m in imu])
    dth = np.array([m.dtheta_b for m in imu])
    dv = np.array([m.dv_b for m in imu])
    perm = [1, 0, 2]  # RFU -> FRD: x <- y, y <- x, z <- -z (and ENU -> NED alike)
    sign = np.array([1.0, 1.0, -1.0])
    readings = pd.DataFrame(
        np.hstack([dth[:, perm] * sign, dv[:, perm] * sign]),
        index=t,
        columns=["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"],
    )
    P = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    rph = transform.mat_to_rph(P @ nav0.C_b_n @ P)
    v = nav0.v_n
    pva = pd.Series(
        {
            "lat": np.degrees(nav0.lat),
            "lon": np.degrees(nav0.lon),
            "alt": nav0.h,
            "VN": v[1],
            "VE": v[0],
            "VD": -v[2],
            "roll": rph[0],
            "pitch": rph[1],
            "heading": rph[2],
        },
        name=nav0.t,
    )
    first = pd.DataFrame(np.zeros((1, 6)), index=[nav0.t], columns=readings.columns)
    increments = strapdown.compute_increments_from_imu(pd.concat([first, readings]), "increment")
    period = 1.0 / config.update_rate_hz
    speed = [
        m for m in messages if type(m) is SpeedSample and m.source == config.aiding and m.t > nav0.t
    ]
    speed = [m for m in speed if abs(m.t / period - round(m.t / period)) < 1e-6]
    vel = pd.DataFrame(
        {"VX": [m.speed for m in speed], "VY": 0.0, "VZ": 0.0}, index=[m.t for m in speed]
    )
    # warm-up on the first second (pyins compiles its numba kernels on first use)
    strapdown.Integrator(pva).integrate(increments.iloc[:200])
    warm = [measurements.BodyVelocity(vel.iloc[:5], 0.1)]
    filters.run_feedback_filter(pva, 10.0, 0.5, 1.0, 5.0, increments.iloc[:200], measurements=warm)
    t0, c0 = time.perf_counter(), time.process_time()
    integrator = strapdown.Integrator(pva)
    integrator.integrate(increments)
    sd_wall, sd_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    filters.run_feedback_filter(
        pva,
        10.0,
        0.5,
        1.0,
        5.0,
        increments,
        measurements=[measurements.BodyVelocity(vel, 0.1)],
        time_step=period,
    )
    ff_wall, ff_cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "imu": len(increments),
        "updates": len(vel),
        "strapdown_wall": sd_wall,
        "strapdown_cpu": sd_cpu,
        "filter_wall": ff_wall,
        "filter_cpu": ff_cpu,
    }


ONE: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "physics": _physics,
    "live_rec": lambda a: _live(a, True),
    "live_norec": lambda a: _live(a, False),
    "export": _export,
    "truth_sensors": _truth_sensors,
    "replay": _replay,
    "nav": _nav,
    "pyins": _pyins,
}


def _campaign(args: argparse.Namespace, workers: int, dask: bool = False) -> dict[str, Any]:
    """The campaign command over ``--campaign-seeds`` trials, in ``workers`` local
    processes or, with ``dask``, on a ``LocalCluster`` of as many single-threaded worker
    processes started here with the project's worker preload (its start-up, the preload's
    warm-up with it, is not timed: a user's cluster runs already)."""
    from vehiclesim.analysis.campaign_command import run_campaign_command
    from vehiclesim.scenario import load_scenario, with_overrides

    sc = with_overrides(load_scenario(args.scenario), duration_s=args.campaign_duration)
    root = args.work / f"campaign_{'dask' if dask else ''}{workers}"
    shutil.rmtree(root, ignore_errors=True)
    seeds = list(range(1, args.campaign_seeds + 1))
    variants = args.campaign_variants.split(",")
    with contextlib.ExitStack() as stack:
        scheduler = None
        if dask:
            from dask.distributed import LocalCluster

            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    preload=["vehiclesim.analysis.dask_preload"],
                )
            )
            scheduler = cluster.scheduler_address
        t0, c0 = time.perf_counter(), time.process_time()
        run_campaign_command(
            [sc], seeds, variants, root, workers=workers, scheduler=scheduler, progress=None
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    # the workers' CPU, reaped when the pool or the cluster closed (a cluster's start-up
    # and warm-up in it: an upper bound there)
    cpu += _children_cpu()
    with (root / "trials.csv").open(newline="") as f:
        trial_walls = [float(row["wall_time_s"]) for row in csv.DictReader(f)]
    return {
        "wall": wall,
        "cpu": cpu,
        "trials": len(seeds) * len(variants),
        "trial_wall": statistics.median(trial_walls),
        "workers": workers,
    }


ONE["campaign_1"] = lambda a: _campaign(a, 1)
ONE["campaign_2"] = lambda a: _campaign(a, 2)
ONE["campaign_dask2"] = lambda a: _campaign(a, 2, dask=True)
CAMPAIGNS = {
    "campaign_1": "1 worker",
    "campaign_2": "2 workers",
    "campaign_dask2": "2-worker local Dask cluster",
}


def _one(args: argparse.Namespace) -> None:
    res = ONE[args.one](args)
    # this process and its largest child (a live run's physics process), both at once
    res["peak_rss_mb"] = (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        + resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    ) / 1024.0
    print("BENCH " + json.dumps(res))


# --- the driver ---------------------------------------------------------------------------


def _measure_rounds(
    args: argparse.Namespace, items: list[str], repeats: int
) -> dict[str, list[dict[str, Any]]]:
    """Each item ``repeats`` times, in rounds (every item once per round), so a machine
    whose speed drifts over the run moves every item alike and their ratios stay fair."""
    res: dict[str, list[dict[str, Any]]] = {item: [] for item in items}
    for _ in range(repeats):
        for item in items:
            res[item] += _measure(args, item, 1)
    return res


def _measure(args: argparse.Namespace, item: str, repeats: int) -> list[dict[str, Any]]:
    cmd = [sys.executable, __file__, "--one", item, "--work", str(args.work)]
    cmd += [args.scenario, "--duration", str(args.duration)]
    cmd += ["--pyins-dir", str(args.pyins_dir)]
    cmd += ["--campaign-seeds", str(args.campaign_seeds)]
    cmd += ["--campaign-duration", str(args.campaign_duration)]
    cmd += ["--campaign-variants", args.campaign_variants]
    cmd += ["--pyins-duration", str(args.pyins_duration)]
    out = []
    for _ in range(repeats):
        p = subprocess.run(cmd, capture_output=True, text=True, check=False)
        line = next((x for x in p.stdout.splitlines() if x.startswith("BENCH ")), None)
        if p.returncode or line is None:
            raise RuntimeError(f"{item}: exit {p.returncode}\n{p.stderr[-3000:]}")
        out.append(json.loads(line[6:]))
    return out


def _median(runs: list[dict[str, Any]], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def _install_pyins(target: Path) -> None:
    if (target / "pyins" / "__init__.py").exists():
        return
    print(f"installing {PYINS_REQUIREMENT} into {target} (not into the project) ...", flush=True)
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--target", str(target)]
        + [PYINS_REQUIREMENT],
        check=True,
    )


def _row(label: str, value: str, note: str = "") -> None:
    print(f"  {label:42s} {value:>22s}  {note}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("scenario", nargs="?", default="trajectory2")
    p.add_argument("--duration", type=float, default=600.0, help="simulated s per run")
    p.add_argument("--repeats", type=int, default=3, help="runs per figure (median shown)")
    p.add_argument("--work", type=Path, default=Path("/tmp/radar-align-bench/runs"))
    p.add_argument("--pyins-dir", type=Path, default=Path("/tmp/radar-align-bench/pyins"))
    p.add_argument("--campaign-seeds", type=int, default=8, help="trials per campaign")
    p.add_argument("--campaign-duration", type=float, default=60.0, help="s per trial")
    p.add_argument(
        "--campaign-repeats", type=int, default=2, help="runs of each campaign (median shown)"
    )
    p.add_argument(
        "--campaign-variants",
        default="full",
        help="comma-separated variants per seed (one drive serves those that differ only "
        "in the filter), e.g. full,odometer,no-gating,odometer-no-gating",
    )
    p.add_argument(
        "--pyins-duration",
        type=float,
        default=30.0,
        help="s of the log pyins runs on (its filter runs at some 100 samples/s)",
    )
    p.add_argument("--skip", default="", help="comma-separated: " + ",".join(ITEMS + ("campaign",)))
    p.add_argument("--one", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one:
        _one(args)
        return
    skip = set(filter(None, args.skip.split(",")))
    args.work.mkdir(parents=True, exist_ok=True)
    if "pyins" not in skip:
        _install_pyins(args.pyins_dir)
    d = args.duration
    print(
        f"{args.scenario}, {d:g} s simulated, median of {args.repeats}; load average "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores at the start",
        flush=True,
    )
    _measure(args, "export", 1)  # also compiles every kernel once
    res = _measure_rounds(args, [i for i in ITEMS if i not in skip and i != "pyins"], args.repeats)
    if "pyins" not in skip:
        res["pyins"] = _measure(args, "pyins", 1)
    if "campaign" not in skip:
        res |= _measure_rounds(args, list(CAMPAIGNS), args.campaign_repeats)
    _report(args, res)


def _report(args: argparse.Namespace, res: dict[str, list[dict[str, Any]]]) -> None:
    print("real-time factor (simulated s / wall s; CPU s in brackets), peak memory:")
    rt = _report_runs(args.duration, res)
    _report_nav(res)
    _report_campaign(res)
    if "live_rec" in res:
        files = res["live_rec"][0]["bytes"]
        print(f"bytes written by a live run with the recording: {sum(files.values()) / 1e6:.1f} MB")
        for name, size in sorted(files.items()):
            print(f"    {name:22s} {size / 1e6:8.2f} MB")
    print("ratios (targets), the median of the rounds' own ratios (their range):")
    for a, b, label, target, percent in (
        ("live_rec", "physics", "live with recording / physics alone", "(<= 1.3)", False),
        ("live_rec", "replay", "live / replay", "(>= 10)", False),
        ("live_rec", "live_norec", "recording overhead", "(< 10 %)", True),
    ):
        if {a, b} <= rt.keys():
            # a round runs its items one after the other: a change of the machine's
            # speed from one round to the next cancels in that round's ratio
            ratios = [x["wall"] / y["wall"] for x, y in zip(res[a], res[b], strict=True)]
            if percent:  # an overhead: the ratio less one
                ratios = [r - 1.0 for r in ratios]
            fmt = "{:7.1%}" if percent else "{:7.2f}"
            spread = f"({fmt.format(min(ratios)).strip()} to {fmt.format(max(ratios)).strip()})"
            _row(label, fmt.format(statistics.median(ratios)), f"{target} {spread}")
    _report_physics_bound(res)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def _report_physics_bound(res: dict[str, list[dict[str, Any]]]) -> None:
    """What bounds a live run whose physics has its own process: that process's CPU
    against the run's wall (near 100 %: the run waits for the physics, whatever the
    parent does) and against the same physics stepped alone (above 1: the physics runs
    slower beside a busy parent on the shared machine; both with their imports)."""
    alone = None
    if "physics" in res:
        alone = statistics.median(r["cpu"] + r["import_cpu"] for r in res["physics"])
    for item, label in (("live_rec", "recording on"), ("live_norec", "recording off")):
        runs = [r for r in res.get(item, []) if r["physics_cpu"] > 0.0]
        if not runs:  # in one process (one CPU): nothing to tell apart
            continue
        busy = statistics.median(r["physics_cpu"] / r["wall"] for r in runs)
        note = f"physics process CPU {_median(runs, 'physics_cpu'):.1f} s"
        if alone:
            note += f", {_median(runs, 'physics_cpu') / alone:.2f}x the physics alone"
        _row(f"live ({label}): physics process busy", f"{busy:7.1%}", f"of the wall; {note}")


def _report_runs(d: float, res: dict[str, list[dict[str, Any]]]) -> dict[str, float]:
    rt: dict[str, float] = {}
    for item, label in (
        ("physics", "physics alone (with its start-up)"),
        ("truth_sensors", "truth and sensors alone"),
        ("live_rec", "live, recording on"),
        ("live_norec", "live, recording off"),
        ("replay", "replay of the saved truth"),
    ):
        if item in res:
            w, c = _median(res[item], "wall"), _median(res[item], "cpu")
            rt[item] = w
            rss = max(r["peak_rss_mb"] for r in res[item])
            _row(label, f"{d / w:7.1f}x ({d / c:6.1f}x)", f"{w:7.1f} s wall, {rss:6.0f} MB peak")
    return rt


def _report_nav(res: dict[str, list[dict[str, Any]]]) -> None:
    if "nav" in res:
        n = res["nav"]
        w, c = _median(n, "wall"), _median(n, "cpu")
        _row(
            "navigation + filter, IMU samples/s",
            f"{n[0]['imu'] / w:10.0f} ({n[0]['imu'] / c:8.0f})",
            f"{w / n[0]['imu'] * 1e6:.1f} us/sample, {n[0]['updates'] / w:.0f} updates/s",
        )
        w, c = _median(n, "runs_wall"), _median(n, "runs_cpu")
        _row(
            "  the same in runs, IMU samples/s",
            f"{n[0]['imu'] / w:10.0f} ({n[0]['imu'] / c:8.0f})",
            f"{w / n[0]['imu'] * 1e6:.1f} us/sample",
        )
    if "pyins" not in res:
        return
    py = res["pyins"][0]
    for key, label in (("strapdown", "pyins strapdown"), ("filter", "pyins feedback filter")):
        w, c = py[f"{key}_wall"], py[f"{key}_cpu"]
        _row(
            f"{label}, IMU samples/s",
            f"{py['imu'] / w:10.0f} ({py['imu'] / c:8.0f})",
            f"{w:.1f} s wall on {py['imu']} samples",
        )
    if "nav" in res:
        ours = res["nav"][0]["imu"] / _median(res["nav"], "wall")
        ours_c = res["nav"][0]["imu"] / _median(res["nav"], "cpu")
        theirs, theirs_c = py["imu"] / py["filter_wall"], py["imu"] / py["filter_cpu"]
        _row("ours / pyins feedback filter", f"{ours / theirs:7.1f}x ({ours_c / theirs_c:5.1f}x)")
        theirs, theirs_c = py["imu"] / py["strapdown_wall"], py["imu"] / py["strapdown_cpu"]
        _row("ours / pyins strapdown", f"{ours / theirs:7.1f}x ({ours_c / theirs_c:5.1f}x)")


def _report_campaign(res: dict[str, list[dict[str, Any]]]) -> None:
    """Trials per minute (median of the runs) and CPU seconds per trial: a trial that
    costs more CPU with two workers than with one is paying for the shared machine (its
    caches, memory, the host's other guests), not for idle time."""
    for key, label in CAMPAIGNS.items():
        if key in res:
            runs = res[key]
            n = runs[0]["trials"]
            walls = ", ".join(f"{n / r['wall'] * 60:.2f}" for r in runs)
            _row(
                f"campaign, {label}",
                f"{n / _median(runs, 'wall') * 60:7.2f} trials/min",
                f"({walls}); {_median(runs, 'cpu') / n:.1f} CPU s a trial",
            )
    for key in ("campaign_2", "campaign_dask2"):
        if "campaign_1" in res and key in res:
            a, b = _median(res["campaign_1"], "wall"), _median(res[key], "wall")
            _row(f"campaign speed-up, 1 -> {CAMPAIGNS[key]}", f"{a / b:7.2f}x", "(>= 1.8)")
    # A sweep of hundreds of trials runs at the rate its trials take while the workers
    # are busy; a short campaign also pays the workers' start and the figures once.
    for key in CAMPAIGNS:
        if key in res and "trial_wall" in res[key][0]:
            w, k = _median(res[key], "trial_wall"), res[key][0]["workers"]
            _row(
                f"  steady rate, {CAMPAIGNS[key]}",
                f"{k / w * 60:7.2f} trials/min",
                f"workers / a trial's own wall ({w:.2f} s, median over the trials)",
            )
    for key in ("campaign_2", "campaign_dask2"):
        if "campaign_1" in res and key in res and "trial_wall" in res[key][0]:
            one = 1 / _median(res["campaign_1"], "trial_wall")
            two = res[key][0]["workers"] / _median(res[key], "trial_wall")
            _row(f"  steady speed-up, 1 -> {CAMPAIGNS[key]}", f"{two / one:7.2f}x")


if __name__ == "__main__":
    main()
