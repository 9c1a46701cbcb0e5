"""What a drive really was, read from its saved truth (truth_physics.npz of a run).

    .venv/bin/python scripts/describe_truth.py RUN_DIR/truth_physics.npz [--radar-lever 0 2.5 0.2]

Prints the drive as phases: turns (heading change and peak yaw rate), accelerations and
decelerations, climbs and descents (height change and grade), slides (side slip over
2 deg) and jumps (all wheels off the ground), plus distance and the largest side slip.
With --odometer it also compares the rear-wheel speed and the true speed (slip).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from align.rotations import rotation_matrix_from_quat
from vehiclesim.truth.truth_log import truth_log_from_npz

WHEEL_RADIUS_M = 0.31


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i, j) where mask is true."""
    d = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def main() -> None:  # noqa: C901 (a report: one section of prints per phenomenon)
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("truth", type=Path)
    p.add_argument("--step", type=float, default=0.1, help="analysis interval, s")
    args = p.parse_args()
    log = truth_log_from_npz(args.truth)
    t_all = log["t"]
    k = max(1, round(args.step / (t_all[1] - t_all[0])))
    idx = np.arange(0, len(t_all), k)
    t = t_all[idx]
    v = np.stack([log["v_e"], log["v_n"], log["v_u"]], 1)[idx]
    q = np.stack([log["q_w"], log["q_x"], log["q_y"], log["q_z"]], 1)[idx]
    C = np.array([rotation_matrix_from_quat(x) for x in q])
    yaw = np.unwrap(np.arctan2(-C[:, 0, 1], C[:, 1, 1]))
    speed = np.linalg.norm(v[:, :2], axis=1)
    h = log["h"][idx]
    dt = np.diff(t, prepend=t[0])
    dist = np.cumsum(speed * dt)
    print(
        f"{args.truth}: {t[-1]:.0f} s, {dist[-1] / 1000:.2f} km, speed 0..{speed.max():.1f} m/s,"
        f" height {h.min():.1f}..{h.max():.1f} m"
    )

    def smooth(x: np.ndarray, n: int = 20) -> np.ndarray:
        return np.convolve(x, np.ones(n) / n, mode="same")

    yaw_rate = smooth(np.gradient(yaw, t))
    accel = smooth(np.gradient(speed, t))
    grade = smooth(np.gradient(h, dist + 1e-9 * np.arange(len(dist))))
    for i, j in _runs(np.abs(yaw_rate) > math.radians(1.0)):
        turn = math.degrees(yaw[j - 1] - yaw[i])
        if abs(turn) > 5:
            print(
                f"  turn      {t[i]:6.1f}-{t[j - 1]:6.1f} s: {turn:+6.1f} deg ("
                f"{'left' if turn > 0 else 'right'}), peak "
                f"{math.degrees(np.abs(yaw_rate[i:j]).max()):.1f}"
                f" deg/s at {speed[i:j].mean():.1f} m/s"
            )
    for label, mask in (("accelerate", accel > 0.1), ("decelerate", accel < -0.1)):
        for i, j in _runs(mask):
            if t[j - 1] - t[i] > 3:
                print(
                    f"  {label:10s}{t[i]:6.1f}-{t[j - 1]:6.1f} s: {speed[i]:5.1f} -> "
                    f"{speed[j - 1]:5.1f} m/s ({accel[i:j].mean():+.2f} m/s^2)"
                )
    for label, mask in (("climb", grade > 0.01), ("descend", grade < -0.01)):
        for i, j in _runs(mask):
            if dist[j - 1] - dist[i] > 50:
                print(
                    f"  {label:10s}{t[i]:6.1f}-{t[j - 1]:6.1f} s: {h[j - 1] - h[i]:+6.1f} m over "
                    f"{dist[j - 1] - dist[i]:5.0f} m (max grade "
                    f"{100 * np.abs(grade[i:j]).max():.1f} %)"
                )
    slip = log["side_slip_deg"]
    air = log["airborne"] > 0.5
    dt_all = t_all[1] - t_all[0]
    for i, j in _runs(np.abs(slip) > 2.0):
        if (j - i) * dt_all > 0.2:
            print(
                f"  slide     {t_all[i]:6.1f}-{t_all[j - 1]:6.1f} s: side slip up to "
                f"{np.abs(slip[i:j]).max():.1f} deg, {(j - i) * dt_all:.2f} s over 2 deg"
            )
    for i, j in _runs(air):
        print(f"  jump      {t_all[i]:6.1f} s: {(j - i) * dt_all:.3f} s airborne")
    print(f"  largest side slip {np.abs(slip).max():.2f} deg; airborne {air.sum() * dt_all:.2f} s")
    omega_rear = 0.5 * (log["wheel_omega_rl"] + log["wheel_omega_rr"])
    v_fwd = np.einsum("ij,ij->i", C[:, :, 1], v)
    odo = omega_rear[idx] * WHEEL_RADIUS_M
    moving = np.abs(v_fwd) > 1.0
    err = np.where(moving, (odo - v_fwd) / np.maximum(np.abs(v_fwd), 1.0), 0.0)
    bad = np.abs(err) > 0.10
    print(
        f"  rear-wheel speed vs true: {100 * np.abs(err[moving]).mean():.2f} % mean |error| while "
        f"moving; > 10 % wrong for {bad.sum() * args.step:.1f} s in {len(_runs(bad))} stretches"
    )


if __name__ == "__main__":
    main()
