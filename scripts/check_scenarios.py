"""Run scenarios' physics and print what the truth shows (no sensors, no filter).

For each scenario: the speed error against the profile after 60 s, the lateral
deviation of the rear axle from the route, and around every scheduled disturbance:
side-slip angle, lateral velocity and their duration over the thresholds (slips),
airborne time (bumps), and the wheel odometer's speed error (throttle/brake events).
Also whether the car really was on the friction patch when the event fired.

    .venv/bin/python scripts/check_scenarios.py trajectory3 wheel-slip [--until 300]

Thresholds the scripted disturbances must reach (the brief for the scenario files):
side-slip > 2 deg or lateral velocity > 0.5 m/s for >= 1 s; >= 0.2 s airborne.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.physics.speed_profile import SpeedProfile, speed_target
from vehiclesim.scenario import Scenario, load_scenario, with_overrides

SLIP_DEG = 2.0  # side-slip threshold, deg
SLIP_VLAT = 0.5  # lateral-velocity threshold, m/s
SLIP_MIN_S = 1.0  # required duration over a threshold, s
AIR_MIN_S = 0.2  # required airborne time, s
ODO_BAD = 0.10  # "badly wrong" odometer: relative error above this


def run(scenario: Scenario, seed: int) -> dict[str, np.ndarray]:
    """Step the physics to the end; per-step arrays of the chassis truth."""
    sim = PhysicsSim(scenario, seed)
    sim.settle()
    n = round(scenario.duration_s * scenario.physics.rate_hz)
    t = np.empty(n)
    p = np.empty((n, 3))
    v_m = np.empty((n, 3))
    yaw = np.empty(n)
    omega = np.empty((n, 4))
    contact = np.empty((n, 4), dtype=bool)
    wall = time.perf_counter()
    for k in range(n):
        st = sim.step()
        C = st.C_m_w
        t[k] = st.t
        p[k] = st.p_w
        v_m[k] = C.T @ st.v_w
        yaw[k] = math.atan2(-C[0, 1], C[1, 1])
        omega[k] = st.wheels.omega
        contact[k] = st.wheels.in_contact
    wall = time.perf_counter() - wall
    print(f"  {n} steps in {wall:.1f} s wall: {scenario.duration_s / wall:.1f}x real time")
    return {"t": t, "p": p, "v_m": v_m, "yaw": yaw, "omega": omega, "contact": contact}


def longest_run(mask: np.ndarray, dt: float) -> float:
    """Longest stretch of consecutive True samples, s."""
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best * dt


def report(scenario: Scenario, d: dict[str, np.ndarray], wheel_radius: float) -> None:
    t, p, v_m = d["t"], d["p"], d["v_m"]
    dt = 1.0 / scenario.physics.rate_hz
    route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
    s = np.empty(len(t))
    lat = np.empty(len(t))
    hint = 0.0
    for k in range(len(t)):
        hint, lat[k] = route.project(p[k, :2], hint)
        s[k] = hint
    v_fwd = v_m[:, 1]
    v_lat = v_m[:, 0]  # + right
    beta = np.degrees(np.arctan2(v_lat, np.maximum(np.abs(v_fwd), 0.5)))
    profile = SpeedProfile.from_points(scenario.speed_profile)
    v_t = speed_target(profile, t)
    err = v_fwd - v_t

    events = scenario.events
    quiet = np.ones(len(t), dtype=bool)
    for e in events:
        quiet &= ~((t > e.t_s - 1.0) & (t < e.t_s + e.duration_s + 15.0))
    for b in scenario.terrain.bumps:
        quiet &= ~((s > b.s_m - 20.0) & (s < b.s_m + 150.0))
    # After 60 s (the paper's acceleration), or 3 s after the first knot in short runs.
    t_from = min(60.0, profile.t_s[min(1, len(profile.t_s) - 1)] + 3.0)
    late = (t > t_from) & quiet
    if late.any():
        print(
            f"  speed error after {t_from:g} s (away from events): rms "
            f"{np.sqrt(np.mean(err[late] ** 2)):.3f} m/s, max |err| "
            f"{np.max(np.abs(err[late])):.3f} m/s"
        )
    moving = (v_fwd > 1.0) & quiet
    print(
        f"  lateral deviation from route (away from events): rms "
        f"{np.sqrt(np.mean(lat[moving] ** 2)):.3f} m, max {np.max(np.abs(lat[moving])):.3f} m;"
        f" whole run max {np.max(np.abs(lat)):.2f} m"
    )
    quiet_moving = moving & (v_fwd > 5.0)
    if quiet_moving.any():
        print(
            f"  ordinary driving: |side-slip| max {np.max(np.abs(beta[quiet_moving])):.2f} deg,"
            f" |v_lat| max {np.max(np.abs(v_lat[quiet_moving])):.3f} m/s"
        )

    # Slips: events grouped by start time (a steer pulse and a gust together are one slip).
    slip_times = sorted({e.t_s for e in events if e.kind in ("steer", "gust")})
    for ts in slip_times:
        kinds = [f"{e.kind} {e.magnitude:g}" for e in events if e.t_s == ts]
        w = (t >= ts - 0.5) & (t <= ts + 8.0)
        k0 = int(np.searchsorted(t, ts))
        on_patch = [pt for pt in scenario.terrain.patches if pt.s_start_m <= s[k0] <= pt.s_end_m]
        over = (np.abs(beta) > SLIP_DEG) | (np.abs(v_lat) > SLIP_VLAT)
        dur_b = longest_run(np.abs(beta[w]) > SLIP_DEG, dt)
        dur_v = longest_run(np.abs(v_lat[w]) > SLIP_VLAT, dt)
        dur = longest_run(over[w], dt)
        ok = "OK " if dur >= SLIP_MIN_S else "LOW"
        where = f"on {on_patch[0].surface} mu {on_patch[0].mu:g}" if on_patch else "OFF patch"
        print(
            f"  [{ok}] slip at {ts:.0f} s ({', '.join(kinds)}): s = {s[k0]:.0f} m "
            f"{where};"
            f" max |beta| {np.max(np.abs(beta[w])):.1f} deg, max |v_lat| "
            f"{np.max(np.abs(v_lat[w])):.2f} m/s; > {SLIP_DEG:g} deg for {dur_b:.2f} s, "
            f"> {SLIP_VLAT:g} m/s for {dur_v:.2f} s, either for {dur:.2f} s; "
            f"max |lateral| {np.max(np.abs(lat[w])):.2f} m, min speed {np.min(v_fwd[w]):.1f} m/s"
        )

    airborne = ~np.any(d["contact"], axis=1)
    for b in scenario.terrain.bumps:
        k0 = int(np.argmin(np.abs(s - b.s_m)))
        w = (t >= t[k0] - 1.0) & (t <= t[k0] + 3.0)
        air = longest_run(airborne[w], dt)
        some = longest_run(~np.all(d["contact"][w], axis=1), dt)
        ok = "OK " if air >= AIR_MIN_S else "LOW"
        print(
            f"  [{ok}] bump at s = {b.s_m:.0f} m (h {b.height_m:g} m, l {b.length_m:g} m) "
            f"reached at t = {t[k0]:.1f} s, {v_fwd[k0]:.1f} m/s: all wheels airborne "
            f"{air:.2f} s (total {np.sum(airborne[w]) * dt:.2f} s), some wheel off "
            f"{some:.2f} s; max |beta| {np.max(np.abs(beta[w])):.1f} deg"
        )

    omega = d["omega"]
    for e in events:
        if e.kind not in ("throttle", "brake"):
            continue
        w = (t >= e.t_s) & (t <= e.t_s + e.duration_s + 1.0)
        k0 = int(np.searchsorted(t, e.t_s))
        on_patch = [pt for pt in scenario.terrain.patches if pt.s_start_m <= s[k0] <= pt.s_end_m]
        v = np.maximum(np.abs(v_fwd[w]), 0.5)
        rear = 0.5 * (omega[w, 2] + omega[w, 3]) * wheel_radius
        front = 0.5 * (omega[w, 0] + omega[w, 1]) * wheel_radius
        e_rear = (rear - v_fwd[w]) / v
        e_front = (front - v_fwd[w]) / v
        worst = np.maximum(np.abs(e_rear), np.abs(e_front))
        bad = longest_run(worst > ODO_BAD, dt)
        ok = "OK " if bad >= 0.5 else "LOW"
        print(
            f"  [{ok}] {e.kind} {e.magnitude:g} at {e.t_s:.0f} s for {e.duration_s:g} s: "
            f"s = {s[k0]:.0f} m {'on ' + on_patch[0].surface if on_patch else 'OFF patch'};"
            f" odometer error rear {np.min(e_rear) * 100:+.0f}..{np.max(e_rear) * 100:+.0f} %,"
            f" front {np.min(e_front) * 100:+.0f}..{np.max(e_front) * 100:+.0f} %; "
            f"> {ODO_BAD * 100:.0f} % for {bad:.1f} s; speed {v_fwd[k0]:.1f} -> "
            f"{v_fwd[w][-1]:.1f} m/s, max |beta| {np.max(np.abs(beta[w])):.1f} deg"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("scenarios", nargs="*", default=["trajectory3", "wheel-slip"])
    ap.add_argument("--until", type=float, default=None, help="stop after this many s")
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args()
    from vehiclesim.physics.vehicle import VehicleParams

    r = VehicleParams().wheel_radius
    for name in args.scenarios:
        sc = load_scenario(name)
        if args.until is not None and args.until < sc.duration_s:
            sc = with_overrides(
                sc,
                duration_s=args.until,
                events=[e.model_dump() for e in sc.events if e.t_s + e.duration_s <= args.until],
            )
        print(f"{name}: {sc.duration_s:g} s at {sc.physics.rate_hz} Hz")
        d = run(sc, sc.seed if args.seed is None else args.seed)
        report(sc, d, r)


if __name__ == "__main__":
    main()
