"""Print the tyre model's key numbers and the cost of one wheel_forces call.

    .venv/bin/python scripts/tyre_curves.py [--plot curves.png]

Numbers: cornering and slip stiffness at the static loads, peak force and the slip at
the peak, sliding friction, understeer gradient of the linear bicycle, and the time per
wheel_forces call (timeit over 10,000 calls, best of 7, CPU time: the machine is shared).
"""

from __future__ import annotations

import argparse
import math
import time
import timeit

import numpy as np

from vehiclesim.physics.vehicle import (
    Commands,
    Contact,
    VehicleParams,
    initial_wheel_dynamics,
    static_loads,
    tyre_forces,
    wheel_forces,
)


def curves(p: VehicleParams, wheel: int, fz: float, mu: float):
    kap = np.linspace(0.0, 1.0, 2001)
    fx = np.array([tyre_forces(p, fz, mu, k, 0.0, wheel)[0] for k in kap])
    alpha = np.radians(np.linspace(0.0, 30.0, 1501))
    fy = -np.array([tyre_forces(p, fz, mu, 0.0, math.tan(a), wheel)[1] for a in alpha])
    return kap, fx, alpha, fy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", help="write a PNG of the pure and combined curves")
    args = ap.parse_args()
    p = VehicleParams()
    loads = static_loads(p)
    d = 1e-6
    print(
        "wheel  Fz[N]   C_alpha[kN/rad]  C_kappa[kN]  mu  Fx_pk/Fz kappa_pk  Fy_pk/Fz "
        "alpha_pk[deg]  locked/peak"
    )
    for wheel in (0, 2):
        for mu in (0.9, 0.5, 0.1):
            fz = loads[wheel]
            ca = -tyre_forces(p, fz, mu, 0.0, d, wheel)[1] / d
            ck = tyre_forces(p, fz, mu, d, 0.0, wheel)[0] / d
            kap, fx, alpha, fy = curves(p, wheel, fz, mu)
            lock = -tyre_forces(p, fz, mu, -1.0, 0.0, wheel)[0]
            print(
                f"{'fl' if wheel == 0 else 'rl'}   {fz:7.0f}  {ca / 1e3:10.1f}  {ck / 1e3:12.1f}"
                f"  {mu:4.1f}  {fx.max() / fz:6.3f}  {kap[fx.argmax()]:7.3f}  "
                f"{fy.max() / fz:7.3f}  {math.degrees(alpha[fy.argmax()]):9.2f}  "
                f"{lock / fx.max():8.3f}"
            )
    # Linear bicycle understeer gradient K = W_f / C_f - W_r / C_r (rad per g).
    cf = 2 * -tyre_forces(p, loads[0], 0.9, 0.0, d, 0)[1] / d
    cr = 2 * -tyre_forces(p, loads[2], 0.9, 0.0, d, 2)[1] / d
    k_us = 2 * loads[0] / cf - 2 * loads[2] / cr
    print(f"understeer gradient {math.degrees(k_us):.2f} deg/g (+ understeer)")

    # Cost of one call: car at 15 m/s, all wheels on flat ground.
    h = p.hardpoint_height + p.wheel_radius
    contact = Contact(
        hit=np.ones(4, bool),
        distance=np.full(4, h - 0.01),
        point_w=np.zeros((4, 3)),
        normal_w=np.tile([0.0, 0.0, 1.0], (4, 1)),
        mu=np.full(4, 0.9),
    )
    v_hp = np.tile([0.1, 15.0, 0.01], (4, 1))
    wd = initial_wheel_dynamics(p, 15.0)
    cmd = Commands(throttle=0.3, steer=0.05)
    omega = np.array([0.01, 0.02, 0.1])
    C = np.eye(3)
    for label, fn in (
        ("wheel_forces", lambda: wheel_forces(p, C, v_hp, contact, wd, cmd, 0.0025)),
        (
            "wheel_forces with omega_w",
            lambda: wheel_forces(p, C, v_hp, contact, wd, cmd, 0.0025, omega),
        ),
    ):
        # CPU time of this process: other jobs on the 2 shared cores do not count.
        ts = timeit.repeat(fn, number=10_000, repeat=7, timer=time.process_time)
        print(
            f"{label}: best {min(ts) / 1e4 * 1e6:.1f} us/call, "
            f"median {sorted(ts)[3] / 1e4 * 1e6:.1f} us/call (CPU time, 10,000 calls x 7)"
        )

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for mu in (0.9, 0.5, 0.1):
            kap, fx, alpha, fy = curves(p, 0, loads[0], mu)
            ax[0].plot(kap, fx, label=f"mu {mu}")
            ax[1].plot(np.degrees(alpha), fy, label=f"mu {mu}")
        for k in (0.05, 0.1, 0.3):
            fyc = [
                -tyre_forces(p, loads[0], 0.9, k, math.tan(a), 0)[1]
                for a in np.radians(np.linspace(0, 30, 301))
            ]
            ax[1].plot(np.linspace(0, 30, 301), fyc, "--", label=f"mu 0.9, kappa {k}")
        ax[0].set(xlabel="slip ratio", ylabel="F_x [N]", title="front tyre, static load")
        ax[1].set(xlabel="slip angle [deg]", ylabel="-F_y [N]")
        for a in ax:
            a.grid(True)
            a.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
