"""What the PyBullet car really does: ride smoothness and tyre behaviour, measured.

    .venv/bin/python scripts/characterize_physics.py [--only NAME ...]

Builds its own scenarios (dicts through ``vehiclesim.scenario.parse_scenario``), drives
them with the scenario Driver in real PyBullet (``PhysicsSim`` + ``TruthBuilder``) and
prints, with units and the value a real car would show:

1. smoothness at a steady 15 m/s, straight, flat and on a 5 % grade, with the default
   terrain roughness and with none: chassis angular rate std per m axis and the std of
   the specific force an ideal IMU measures (per physics step and at the IMU rate),
   split into frequency bands (driver/body < 2 Hz, ride 2-20 Hz, > 20 Hz: numerical);
2. tyres: rear slip ratio under 0.2 g traction; side slip and slip angles in a steady
   0.3 g turn (R 50 m, 12.13 m/s); full throttle on ice (spin), full brake on ice and on
   a dry road (lock, deceleration against mu g); a steering pulse on ice (slide) and the
   same pulse on a dry road.

Takes about a minute on this machine. Measurement windows are chosen after the
transients (the script prints them).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.physics.vehicle import Commands, VehicleParams
from vehiclesim.scenario import Scenario, parse_scenario
from vehiclesim.sensors.imu import inverse_strapdown_step_f
from vehiclesim.truth.builder import TruthBuilder

G = 9.80665  # m/s^2, for "g" in the printout
PARAMS = VehicleParams()
LR = PARAMS.com_ahead_of_rear_axle  # m, rear axle to CoM


# --------------------------------------------------------------------------- scenarios


def scenario(
    name: str,
    duration_s: float,
    segments: list[dict],
    speed: list[tuple[float, float]],
    terrain: dict | None = None,
    events: list[dict] | None = None,
    transition_m: float = 20.0,
) -> Scenario:
    """A scenario from a few dicts (schema: vehiclesim/scenario.py). Heading east."""
    return parse_scenario(
        {
            "name": name,
            "duration_s": duration_s,
            "origin": {"heading_deg": 90.0},
            "route": {"segments": segments, "transition_m": transition_m},
            "speed_profile": [{"t_s": t, "speed_mps": v} for t, v in speed],
            "terrain": terrain or {},
            "events": events or [],
            "sensors": {"ideal": True},
        },
        name,
    )


@dataclass
class Run:
    """Per-physics-step records of one drive (rows = steps from t = 0).

    t (k,) s; v_n (k, 3) m/s of the rear axle centre (ENU); C_m_n (k, 3, 3);
    omega_m (k, 3) rad/s (omega_wm_m); f_b (k, 3) m/s^2 specific force of an ideal IMU
    over each step (step k-1 -> k, row 0 repeats row 1); imu_f_b (j, 3) m/s^2 at the
    IMU rate; wheel_* (k, 4); side_slip_deg (k,); steer (k,) commanded rad;
    throttle, brake (k,); lateral_m (k,) offset from the route, m (+ left)."""

    t: np.ndarray
    v_n: np.ndarray
    C_m_n: np.ndarray
    omega_m: np.ndarray
    f_b: np.ndarray
    imu_t: np.ndarray
    imu_f_b: np.ndarray
    wheel_omega: np.ndarray
    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    load: np.ndarray
    in_contact: np.ndarray
    side_slip_deg: np.ndarray
    steer: np.ndarray
    throttle: np.ndarray
    brake: np.ndarray
    lateral_m: np.ndarray
    rate_hz: int
    wall_s: float

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0) & (self.t <= t1)

    @property
    def v_m(self) -> np.ndarray:
        """(k, 3) m/s, rear-axle velocity in m (x right, y forward, z up)."""
        return np.einsum("kji,kj->ki", self.C_m_n, self.v_n)

    @property
    def v_forward(self) -> np.ndarray:
        return self.v_m[:, 1]


Pedals = Callable[[float, float], "tuple[float, float] | None"]


class PedalOverride:
    """A driver for :class:`PhysicsSim`: the scenario Driver steers (route following,
    steer events); ``pedals(t, v_forward)`` -> (throttle, brake), or None to leave the
    Driver's speed control in charge. Open-loop pedals make the measurements independent
    of the speed controller's tuning (demand limits, traction control)."""

    def __init__(self, inner, pedals: Pedals):
        self.inner = inner
        self.pedals = pedals

    @property
    def last(self):
        return self.inner.last

    def reset(self) -> None:
        self.inner.reset()

    def commands(self, t: float, chassis) -> Commands:
        cmd = self.inner.commands(t, chassis)
        C, v = chassis.C_m_w, chassis.v_w
        forced = self.pedals(t, float(C[:, 1] @ v))
        if forced is None:
            return cmd
        return Commands(throttle=forced[0], brake=forced[1], steer=cmd.steer)

    def chassis_force_w(self, t: float, chassis) -> np.ndarray:
        return self.inner.chassis_force_w(t, chassis)


def hold(t0: float, t1: float, throttle: float = 0.0, brake: float = 0.0) -> Pedals:
    """Pedals fixed over [t0, t1) s, the speed controller otherwise."""
    return lambda t, v: (throttle, brake) if t0 <= t < t1 else None


def throttle_for_accel(a: float, v: float, p: VehicleParams = PARAMS) -> float:
    """Open-loop throttle (0..1) for a forward acceleration a (m/s^2) at speed v (m/s) on
    a level road: drive force = (m + 4 I_w / r^2) a + rolling + aero drag, from the
    vehicle parameters (so the measured acceleration checks the force balance too)."""
    m_eff = p.mass + 4.0 * p.wheel_inertia / p.wheel_radius**2
    f = m_eff * a + p.rolling_resistance * p.mass * G + 0.5 * p.air_density * p.drag_area * v * v
    torque = 0.5 * f * p.wheel_radius  # per driven wheel
    t_max = min(p.max_drive_torque, p.max_power / (2.0 * max(v, 0.1) / p.wheel_radius))
    return min(torque / t_max, 1.0)


def drive(sc: Scenario, seed: int = 0, pedals: Pedals | None = None) -> Run:
    """Settle, then run the scenario's duration; record everything per physics step."""
    w0 = time.perf_counter()
    sim = PhysicsSim(sc, seed)
    if pedals is not None:
        sim.driver = PedalOverride(sim.driver, pedals)
    builder = TruthBuilder(sc)
    rate = sc.physics.rate_hz
    dec = rate // sc.sensors.imu.rate_hz
    n = round(sc.duration_s * rate)
    rec: dict[str, list] = {
        k: []
        for k in (
            "t",
            "v",
            "C",
            "w",
            "f",
            "wo",
            "sr",
            "sa",
            "ld",
            "ic",
            "ss",
            "st",
            "th",
            "br",
            "lat",
        )
    }
    imu_t, imu_f, acc, k_acc = [], [], np.zeros(3), 0
    prev = None
    st = sim.settle()
    for i in range(n + 1):
        if i:
            st = sim.step()
        row = builder.step(st)
        if prev is not None:
            dt = row.t - prev.t
            _, dv = inverse_strapdown_step_f(
                prev.C_b_n.tolist(),
                row.C_b_n.tolist(),
                tuple(prev.imu_v_n.tolist()),
                tuple(row.imu_v_n.tolist()),
                prev.imu_lat,
                row.imu_lat,
                prev.imu_h,
                row.imu_h,
                dt,
            )
            f = np.array(dv) / dt
            acc += f
            k_acc += 1
            if k_acc == dec:
                imu_t.append(row.t)
                imu_f.append(acc / dec)
                acc, k_acc = np.zeros(3), 0
        else:
            f = np.full(3, np.nan)
        prev = row
        w = row.wheels
        cmd = sim.last_cmd
        rec["t"].append(row.t)
        rec["v"].append(row.v_n)
        rec["C"].append(row.C_m_n)
        rec["w"].append(row.omega_wm_m)
        rec["f"].append(f)
        rec["wo"].append(w.omega)
        rec["sr"].append(w.slip_ratio)
        rec["sa"].append(w.slip_angle)
        rec["ld"].append(w.load)
        rec["ic"].append(w.in_contact)
        rec["ss"].append(row.side_slip_deg)
        rec["st"].append(cmd.steer)
        rec["th"].append(cmd.throttle)
        rec["br"].append(cmd.brake)
        rec["lat"].append(getattr(getattr(sim.driver, "last", None), "lateral_m", math.nan))
    sim.close()
    a = {k: np.array(v) for k, v in rec.items()}
    a["f"][0] = a["f"][1]
    return Run(
        a["t"],
        a["v"],
        a["C"],
        a["w"],
        a["f"],
        np.array(imu_t),
        np.array(imu_f),
        a["wo"],
        a["sr"],
        a["sa"],
        a["ld"],
        a["ic"],
        a["ss"],
        a["st"],
        a["th"],
        a["br"],
        a["lat"],
        rate,
        time.perf_counter() - w0,
    )


# --------------------------------------------------------------------------- analysis


def band_std(x: np.ndarray, rate_hz: float, bands: tuple[tuple[float, float], ...]) -> list[float]:
    """Std (units of x) of the mean-removed, linearly detrended signal x (k,) in each
    frequency band [lo, hi) Hz, from the one-sided FFT power (Parseval); the band
    variances add up to the total variance of the detrended signal."""
    k = x.size
    tt = np.arange(k)
    x = x - np.polyval(np.polyfit(tt, x, 1), tt)
    X = np.fft.rfft(x)
    p = np.abs(X) ** 2 / k**2
    p[1:] *= 2.0
    if k % 2 == 0:
        p[-1] /= 2.0
    f = np.fft.rfftfreq(k, 1.0 / rate_hz)
    return [float(math.sqrt(p[(f >= lo) & (f < hi)].sum())) for lo, hi in bands]


def peak_frequency(x: np.ndarray, rate_hz: float, f_min: float = 0.3) -> float:
    """Frequency (Hz) of the largest FFT power above f_min of the detrended signal."""
    tt = np.arange(x.size)
    x = x - np.polyval(np.polyfit(tt, x, 1), tt)
    p = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / rate_hz)
    m = f >= f_min
    return float(f[m][np.argmax(p[m])])


def slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope dy/dt."""
    return float(np.polyfit(t, y, 1)[0])


def com_horizontal_accel(r: Run, smooth_s: float = 0.1) -> np.ndarray:
    """(k,) m/s^2, magnitude of the horizontal acceleration of the CoM: finite
    differences of its ENU velocity (v_n + C_m_n (omega x r_cg)), averaged over
    ``smooth_s`` (a friction-circle check: it cannot exceed ~mu g for long)."""
    r_cg = PARAMS.com_m
    v_cg = r.v_n + np.einsum("kij,kj->ki", r.C_m_n, np.cross(r.omega_m, r_cg))
    n = max(1, round(smooth_s * r.rate_hz))
    a = np.zeros_like(v_cg)
    a[n:] = (v_cg[n:] - v_cg[:-n]) * (r.rate_hz / n)
    return np.hypot(a[:, 0], a[:, 1])


BANDS = ((0.0, 2.0), (2.0, 20.0), (20.0, 1e9))
AXES = ("x (pitch)", "y (roll)", "z (yaw)")
F_AXES = ("x right", "y fwd", "z up")


def _fmt3(v: np.ndarray, fmt: str = "{:.3g}") -> str:
    return " / ".join(fmt.format(x) for x in v)


# --------------------------------------------------------------------------- experiments


def smoothness() -> dict:
    """Steady 15 m/s straight: flat / 5 % grade x default / zero roughness."""
    out = {}
    t0, t1 = 20.0, 45.0
    print(
        f"\n== 1. Smoothness at a steady 15 m/s, straight (window t = {t0:.0f}-{t1:.0f} s, "
        f"{t1 - t0:.0f} s; ramp 0 -> 15 m/s over 10 s before) =="
    )
    print(
        "   real car (good paved road, 15 m/s): vertical acceleration ~0.1-0.3 m/s^2 rms with the "
        "body bounce at 1-1.5 Hz\n   and wheel hop at 10-15 Hz; pitch / roll rate ~0.3-1.5 deg/s "
        "std; plus engine/driveline vibration\n   > 20 Hz of ~0.05-0.5 m/s^2 at a body-mounted "
        "IMU (absent here: no engine, no unsprung mass)"
    )
    default_rms = 0.01  # scenario.Terrain default roughness_rms_m
    for grade in (0.0, 5.0):
        for rms in (default_rms, 0.0):
            terrain = {"roughness_rms_m": rms}
            if grade:
                terrain["grades"] = [{"s_start_m": 30.0, "s_end_m": 2000.0, "grade_percent": grade}]
            name = f"smooth-g{grade:.0f}-r{rms * 1000:.0f}mm"
            r = drive(
                scenario(
                    name,
                    t1,
                    [{"length_m": 2000.0}],
                    [(0.0, 0.0), (10.0, 15.0), (t1, 15.0)],
                    terrain,
                )
            )
            m = r.window(t0, t1)
            mi = (r.imu_t >= t0) & (r.imu_t <= t1)
            w_deg = np.degrees(r.omega_m[m])
            f_b = r.f_b[m]
            f_imu = r.imu_f_b[mi]
            v = r.v_forward[m]
            res = {
                "omega_std_deg_s": w_deg.std(axis=0),
                "f_std": f_b.std(axis=0),
                "f_imu_std": f_imu.std(axis=0),
                "f_bands": np.array([band_std(f_b[:, j], r.rate_hz, BANDS) for j in range(3)]),
                "w_bands": np.array([band_std(w_deg[:, j], r.rate_hz, BANDS) for j in range(3)]),
                "f_z_peak_hz": peak_frequency(f_b[:, 2], r.rate_hz),
                "f_mean": f_b.mean(axis=0),
                "v_mean": v.mean(),
                "v_std": v.std(),
                "lat_std": np.nanstd(r.lateral_m[m]),
                "pitch_deg": np.degrees(np.arcsin(r.C_m_n[m][:, 2, 1])).mean(),
            }
            out[name] = res
            print(
                f"\n-- grade {grade:.0f} %, roughness rms {rms * 1000:.0f} mm "
                f"(min wavelength 4 m) [{r.wall_s:.1f} s wall]"
            )
            print(
                f"   speed {res['v_mean']:.3f} +- {res['v_std']:.4f} m/s, route offset std "
                f"{res['lat_std'] * 100:.2f} cm, mean pitch {res['pitch_deg']:+.3f} deg "
                f"(grade {math.degrees(math.atan(grade / 100)):.3f} deg)"
            )
            print(
                f"   angular rate std, deg/s, m axes {', '.join(AXES)}: "
                f"{_fmt3(res['omega_std_deg_s'])}"
            )
            for j, ax in enumerate(AXES):
                print(f"      {ax:9s} by band <2 / 2-20 / >20 Hz: {_fmt3(res['w_bands'][j])}")
            print(
                f"   specific force std, m/s^2, IMU axes {', '.join(F_AXES)}: per step "
                f"({r.rate_hz} Hz) {_fmt3(res['f_std'])}; IMU {len(f_imu) / (t1 - t0):.0f} Hz "
                f"{_fmt3(res['f_imu_std'])}"
            )
            for j, ax in enumerate(F_AXES):
                print(f"      {ax:9s} by band <2 / 2-20 / >20 Hz: {_fmt3(res['f_bands'][j])}")
            print(
                f"   vertical specific force: mean {res['f_mean'][2]:.4f} m/s^2, "
                f"spectral peak {res['f_z_peak_hz']:.2f} Hz"
            )
    return out


def traction() -> dict:
    """0.2 g acceleration on a dry straight road."""
    a_cmd = 0.2 * G
    r = drive(
        scenario(
            "traction-0.2g", 12.0, [{"length_m": 1000.0}], [(0.0, 0.0)], {"roughness_rms_m": 0.0}
        ),
        pedals=lambda t, v: (throttle_for_accel(a_cmd, v), 0.0) if t >= 0.5 else None,
    )
    t0, t1 = 4.0, 11.0
    m = r.window(t0, t1)
    a = slope(r.t[m], r.v_forward[m])
    rear = r.slip_ratio[m][:, 2:].mean()
    front = r.slip_ratio[m][:, :2].mean()
    fz_r = r.load[m][:, 2:].mean()
    v = r.v_forward[m]
    # Rear tyre force: m a + drag + rolling (all 4 wheels) shared by the 2 driven wheels.
    drag = 0.5 * PARAMS.air_density * PARAMS.drag_area * (v**2).mean()
    fx = 0.5 * (PARAMS.mass * a + drag + PARAMS.rolling_resistance * PARAMS.mass * G)
    print(
        "\n== 2a. Traction: 0.2 g (open-loop throttle) on a dry road (mu 0.9), window t = "
        f"{t0:.0f}-{t1:.0f} s, "
        f"{v.min():.1f}-{v.max():.1f} m/s [{r.wall_s:.1f} s wall]"
    )
    print(f"   measured acceleration {a:.3f} m/s^2 ({a / G:.3f} g)")
    print(
        f"   rear (driven) slip ratio {rear * 100:.2f} % (min "
        f"{r.slip_ratio[m][:, 2:].min() * 100:.2f}"
        f", max {r.slip_ratio[m][:, 2:].max() * 100:.2f} %); front (free) {front * 100:+.3f} %"
    )
    print(
        f"   rear load {fz_r:.0f} N/wheel, tyre force ~{fx:.0f} N/wheel -> mu used {fx / fz_r:.3f},"
        f" slip stiffness {fx / rear / fz_r:.1f} Fz per unit slip"
    )
    print(
        "   real car: longitudinal slip stiffness ~15-30 Fz per unit slip -> ~1-2.5 % slip at 0.2 g"
    )
    return {"a": a, "rear": rear, "front": front, "fx": fx, "fz": fz_r}


def steady_turn() -> dict:
    """R = 50 m at 12.13 m/s (0.3 g) on a dry road."""
    R, v = 50.0, math.sqrt(0.3 * G * 50.0)
    r = drive(
        scenario(
            "turn-0.3g",
            32.0,
            [
                {"length_m": 60.0},
                {"length_m": 2 * math.pi * R, "turn_deg": 360.0},
                {"length_m": 200.0},
            ],
            [(0.0, 0.0), (7.0, v), (32.0, v)],
            {"roughness_rms_m": 0.0},
        )
    )
    t0, t1 = 14.0, 30.0
    m = r.window(t0, t1)
    vf = r.v_forward[m].mean()
    yaw_rate = r.omega_m[m][:, 2].mean()
    ay = r.imu_f_b[(r.imu_t >= t0) & (r.imu_t <= t1)][:, 0].mean()  # lateral (x right) sf
    beta_r = r.side_slip_deg[m].mean()
    # CoM side slip from the rear-axle one: v_lat(CoM) = v_lat(rear) + l_r r.
    v_m = r.v_m[m]
    beta_cg = np.degrees(np.arctan2(-(v_m[:, 0] - LR * r.omega_m[m][:, 2]), v_m[:, 1])).mean()
    sa = np.degrees(r.slip_angle[m])
    sa_f, sa_r = sa[:, :2].mean(), sa[:, 2:].mean()
    steer = np.degrees(r.steer[m]).mean()
    ack = math.degrees(math.atan(PARAMS.wheelbase / R))
    C = r.C_m_n[m]
    roll = np.degrees(np.arctan2(-C[:, 2, 0], C[:, 2, 2])).mean()  # C = Rz Rx Ry(roll)
    ay_kin = vf * yaw_rate
    # Axle lateral forces from the steady moment balance about the CoM, per tyre.
    lf = PARAMS.wheelbase - LR
    fy_f = PARAMS.mass * ay_kin * LR / PARAMS.wheelbase / 2.0
    fy_r = PARAMS.mass * ay_kin * lf / PARAMS.wheelbase / 2.0
    print(
        f"\n== 2b. Steady turn R {R:.0f} m at {v:.2f} m/s (0.3 g), dry, window t = "
        f"{t0:.0f}-{t1:.0f} s [{r.wall_s:.1f} s wall]"
    )
    print(
        f"   speed {vf:.2f} m/s, yaw rate {math.degrees(yaw_rate):.2f} deg/s -> radius "
        f"{vf / yaw_rate:.1f} m, lateral specific force {ay:+.3f} m/s^2 ({ay / G:+.3f} g; "
        f"v r = {vf * yaw_rate:.3f})"
    )
    print(
        f"   side slip (truth side_slip_deg, rear axle) {beta_r:+.3f} deg; at the CoM "
        f"{beta_cg:+.3f} deg (+ = velocity left of the nose)"
    )
    print(
        f"   slip angles front {sa_f:+.3f} deg, rear {sa_r:+.3f} deg (+ = patch slides left); "
        f"per wheel fl fr rl rr {_fmt3(sa.mean(axis=0), '{:+.3f}')} deg"
    )
    print(
        f"   bicycle steer {steer:.3f} deg, Ackermann L/R {ack:.3f} deg -> excess "
        f"{steer - ack:+.3f} deg = understeer gradient {(steer - ack) / 0.3:.2f} deg/g; "
        f"route offset {np.nanmean(r.lateral_m[m]) * 100:+.1f} cm"
    )
    print(
        f"   effective cornering stiffness per tyre: front {fy_f / math.radians(-sa_f) / 1e3:.0f}"
        f" kN/rad, rear {fy_r / math.radians(-sa_r) / 1e3:.0f} kN/rad (Fy {fy_f:.0f} / "
        f"{fy_r:.0f} N); body roll {roll:+.2f} deg = {abs(roll) / (ay_kin / G):.1f} deg/g"
    )
    print(
        "   real sedan: cornering stiffness 60-100 kN/rad per tyre at nominal load, slip angles "
        "~0.5-1.5 deg at 0.3 g,\n   understeer gradient ~1-4 deg/g, roll gradient ~4-7 deg/g; "
        "CoM side slip ~ l_r / R - alpha_r"
    )
    return {
        "beta_rear": beta_r,
        "beta_cg": beta_cg,
        "sa_front": sa_f,
        "sa_rear": sa_r,
        "ay": ay,
        "steer_excess": steer - ack,
        "roll_deg": roll,
    }


def _ice_scenario(
    name: str,
    events: list[dict],
    mu: float = 0.1,
    v: float = 8.0,
    duration: float = 16.0,
    patch_m: tuple[float, float] = (40.0, 600.0),
    segments: list[dict] | None = None,
) -> Scenario:
    """Straight (or ``segments``) dry road with a friction patch over ``patch_m`` (route
    distance, m); the speed ramps 0 -> v at 2 m/s^2 and then holds."""
    ramp = max(v / 2.0, 1.0)
    return scenario(
        name,
        duration,
        segments or [{"length_m": 1000.0}],
        [(0.0, 0.0), (ramp, v), (max(duration, ramp + 1.0), v)],
        {
            "roughness_rms_m": 0.0,
            "patches": [
                {"s_start_m": patch_m[0], "s_end_m": patch_m[1], "mu": mu, "surface": "ice"}
            ],
        },
        events,
    )


def ice_throttle() -> dict:
    r = drive(_ice_scenario("ice-throttle", []), pedals=hold(9.0, 10.5, throttle=1.0))
    m = r.window(9.0, 10.5)
    sr = r.slip_ratio[m][:, 2:]
    v = r.v_forward[m]
    wr = r.wheel_omega[m][:, 2:].mean(axis=1) * PARAMS.wheel_radius
    a = slope(r.t[m], v)
    ss = np.abs(r.side_slip_deg[r.window(9.0, 14.0)]).max()
    yaw = np.degrees(np.abs(r.omega_m[r.window(9.0, 14.0)][:, 2])).max()
    print(
        f"\n== 2c. Full throttle on ice (mu 0.1) at {v[0]:.1f} m/s for 1.5 s "
        f"[{r.wall_s:.1f} s wall]"
    )
    print(
        f"   rear slip ratio: mean {sr.mean():.2f}, max {sr.max():.2f} (wheel speed "
        f"{wr.max():.1f} m/s vs ground {v.max():.1f} m/s); front "
        f"{r.slip_ratio[m][:, :2].mean():+.3f}"
    )
    print(
        f"   acceleration {a:.3f} m/s^2 (rear-axle grip limit ~ mu g x rear load share "
        f"{0.1 * G * LR / PARAMS.wheelbase:.3f}); after it (5 s): max |side slip| "
        f"{ss:.2f} deg, max |yaw rate| {yaw:.2f} deg/s"
    )
    print(
        "   real RWD car, no traction control: the rear wheels flare to several times the road "
        "speed (rev limiter);\n   on a real road asymmetries then kick the tail out, here the "
        "straight, smooth, symmetric road keeps it straight"
    )
    return {"sr_mean": sr.mean(), "sr_max": sr.max(), "a": a, "side_slip_max": ss}


def brake(mu: float, v0: float) -> dict:
    t_b = 9.0 if mu < 0.5 else 13.0  # ice from s = 40 m is reached at ~7 s
    dur = 3.0 if mu < 0.5 else 1.5
    sc = _ice_scenario(f"brake-mu{mu}", [], mu=mu, v=v0, duration=t_b + dur + 1)
    r = drive(sc, pedals=hold(t_b, t_b + dur, brake=1.0))
    m = r.window(t_b + 0.3, t_b + dur - 0.1)
    v = r.v_forward[m]
    wr = np.abs(r.wheel_omega[m]) * PARAMS.wheel_radius
    locked_frac = (wr < 0.1 * v[:, None]).mean(axis=0)
    a = -slope(r.t[m], v)
    surface = "ice" if mu < 0.5 else "dry road"
    print(
        f"\n== 2d. Full brake on {surface} (mu {mu}) from "
        f"{r.v_forward[r.window(t_b - 0.1, t_b)].mean():.1f}"
        f" m/s, window {t_b + 0.3:.1f}-{t_b + dur - 0.1:.1f} s, {v.min():.1f}-{v.max():.1f} m/s "
        f"[{r.wall_s:.1f} s wall]"
    )
    print(
        f"   max |omega r| / v per wheel fl fr rl rr: "
        f"{_fmt3((wr / v[:, None]).max(axis=0), '{:.4f}')}; fraction of steps locked "
        f"(|omega r| < 0.1 v): {_fmt3(locked_frac, '{:.2f}')}"
    )
    print(
        f"   deceleration {a:.3f} m/s^2 = {a / (mu * G):.3f} mu g (mu g = {mu * G:.3f}); "
        f"slip ratio {_fmt3(r.slip_ratio[m].mean(axis=0), '{:+.2f}')}"
    )
    print(
        "   real car without ABS: all wheels lock (slip -1); locked-tyre (sliding) friction "
        "~0.7-0.9 of the peak: ~0.7-0.8 g dry, ~0.05-0.1 g ice"
    )
    return {
        "decel": a,
        "ratio": a / (mu * G),
        "wr_over_v_max": (wr / v[:, None]).max(),
        "locked_frac": locked_frac.min(),
    }


def steer_pulse(mu: float, deg: float = 5.0) -> dict:
    v0 = 10.0
    sc = _ice_scenario(
        f"pulse-mu{mu}",
        [{"t_s": 10.0, "duration_s": 2.0, "kind": "steer", "magnitude": deg}],
        mu=mu,
        v=v0,
        duration=16.0,
    )
    r = drive(sc)
    m = r.window(10.0, 13.0)
    v_m = r.v_m[m]
    mi = (r.imu_t >= 10.0) & (r.imu_t <= 13.0)
    ay = np.abs(r.imu_f_b[mi][:, 0]).max()
    ss = np.abs(r.side_slip_deg[m]).max()
    vl = np.abs(v_m[:, 0]).max()
    yaw = np.degrees(np.abs(r.omega_m[m][:, 2])).max()
    steer = np.degrees(np.abs(r.steer[m])).max()
    a_cg = com_horizontal_accel(r)[m].max()
    demand = v0**2 * math.tan(math.radians(steer)) / PARAMS.wheelbase
    sa = np.degrees(np.abs(r.slip_angle[m])).max(axis=0)
    surface = "ice" if mu < 0.5 else "dry road"
    print(
        f"\n== 2e. Steering pulse +{deg:.0f} deg for 2 s on {surface} (mu {mu}) at {v0:.0f} m/s "
        f"[{r.wall_s:.1f} s wall]"
    )
    print(
        f"   max steer {steer:.2f} deg -> kinematic lateral demand v^2 tan(d)/L = {demand:.2f} "
        f"m/s^2 ({demand / (mu * G):.1f} mu g)"
    )
    print(
        f"   max |lateral specific force| {ay:.3f} m/s^2 = {ay / (mu * G):.2f} mu g; max yaw rate "
        f"{yaw:.2f} deg/s (kinematic "
        f"{math.degrees(v0 * math.tan(math.radians(steer)) / PARAMS.wheelbase):.2f})"
    )
    print(
        f"   max |side slip| {ss:.2f} deg, max |lateral velocity| at the rear axle {vl:.3f} m/s; "
        f"max |slip angle| fl fr rl rr {_fmt3(sa, '{:.2f}')} deg"
    )
    print(
        f"   max horizontal CoM acceleration (0.1 s mean) {a_cg:.3f} m/s^2 = "
        f"{a_cg / (mu * G):.2f} mu g"
    )
    print(
        "   real car: lateral acceleration saturates at ~mu g; an understeering sedan ploughs "
        "(front slip angles large,\n   yaw rate far below v tan(d) / L) when the demand "
        "exceeds the grip; on a dry road it follows the steering"
    )
    return {
        "ay": ay,
        "ay_ratio": ay / (mu * G),
        "side_slip_max": ss,
        "v_lat_max": vl,
        "a_cg_ratio": a_cg / (mu * G),
    }


TURN_SEGMENTS = [
    {"length_m": 60.0},
    {"length_m": 2 * math.pi * 50.0, "turn_deg": 360.0},
    {"length_m": 200.0},
]


def ice_in_turn() -> dict:
    """R 50 m turn at 12.13 m/s (0.3 g demand); ice (mu 0.1) from s = 200 m in the turn."""
    v = math.sqrt(0.3 * G * 50.0)
    r = drive(_ice_scenario("ice-turn", [], 0.1, v, 30.0, (200.0, 400.0), TURN_SEGMENTS))
    s = np.cumsum(np.r_[0.0, np.linalg.norm(r.v_n[1:, :2], axis=1) / r.rate_hz])
    t_ice = float(r.t[np.searchsorted(s, 205.0)])  # the rear axle is on the ice
    m = r.window(t_ice, t_ice + 6.0)
    mi = (r.imu_t >= t_ice) & (r.imu_t <= t_ice + 6.0)
    ay = r.imu_f_b[mi][:, 0]
    yaw = r.omega_m[m][:, 2]
    vf = r.v_forward[m]
    sa = np.degrees(r.slip_angle[m])
    print(
        f"\n== 2f. Turn R 50 m at {v:.2f} m/s (0.3 g) runs onto ice (mu 0.1) at t = {t_ice:.1f} s; "
        f"6 s after [{r.wall_s:.1f} s wall]"
    )
    a_cg = com_horizontal_accel(r)
    before = r.window(t_ice - 3.0, t_ice)
    print(
        f"   horizontal CoM acceleration: before {a_cg[before].mean():.2f} m/s^2; on ice max "
        f"{a_cg[m].max():.3f} m/s^2 = {a_cg[m].max() / (0.1 * G):.2f} mu g, mean of the last 3 s "
        f"{a_cg[m][-3 * r.rate_hz :].mean() / (0.1 * G):.2f} mu g; max |lateral specific force| "
        f"{np.abs(ay).max():.3f} m/s^2"
    )
    print(
        f"   v / yaw rate at the end {vf[-1] / yaw[-1]:.0f} m (route radius 50 m; v^2 / mu g = "
        f"{vf[-1] ** 2 / (0.1 * G):.0f} m); route offset at the end {r.lateral_m[m][-1]:+.2f} m;"
        f" steer {np.degrees(r.steer[m][-1]):.1f} deg"
    )
    print(
        f"   max |slip angle| fl fr rl rr {_fmt3(np.abs(sa).max(axis=0), '{:.2f}')} deg; side slip "
        f"(rear axle) range {r.side_slip_deg[m].min():+.2f} .. {r.side_slip_deg[m].max():+.2f} deg"
    )
    print(
        "   real car: runs wide on the ice (terminal understeer) with the acceleration at "
        "~mu g and a growing side slip"
    )
    return {"a_cg_ratio": a_cg[m].max() / (0.1 * G), "offset_end": r.lateral_m[m][-1]}


def power_oversteer() -> dict:
    """5 m/s (0.05 g) in the R 50 m turn on ice, then full throttle for 1.5 s."""
    t_on = 30.0
    r = drive(
        _ice_scenario(
            "ice-power-oversteer", [], 0.1, 5.0, t_on + 5.0, (70.0, 400.0), TURN_SEGMENTS
        ),
        pedals=hold(t_on, t_on + 1.5, throttle=1.0),
    )
    before = r.window(t_on - 3.0, t_on)
    m = r.window(t_on, t_on + 5.0)
    ss = r.side_slip_deg[m]
    vl = r.v_m[m][:, 0]
    yaw = np.degrees(r.omega_m[m][:, 2])
    i_max = int(np.argmax(np.abs(ss)))
    a_cg = com_horizontal_accel(r)[m].max()
    print(
        f"\n== 2g. Power oversteer: R 50 m turn on ice (mu 0.1) at 5 m/s, full throttle for 1.5 s "
        f"at t = {t_on:.0f} s; 5 s after [{r.wall_s:.1f} s wall]"
    )
    print(
        f"   before: side slip {r.side_slip_deg[before].mean():+.2f} deg, yaw rate "
        f"{np.degrees(r.omega_m[before][:, 2]).mean():.2f} deg/s, rear slip ratio "
        f"{r.slip_ratio[before][:, 2:].mean():+.3f}"
    )
    print(
        f"   after: max |side slip| {abs(ss[i_max]):.1f} deg at t = {r.t[m][i_max]:.2f} s, max "
        f"|lateral velocity| rear axle {np.abs(vl).max():.2f} m/s, max yaw rate {yaw.max():.1f}"
        f" deg/s (path {np.degrees(5.0 / 50.0):.1f}); rear slip ratio max "
        f"{r.slip_ratio[m][:, 2:].max():.2f}"
    )
    print(
        f"   side slip at +0.5 / 1.0 / 1.5 s: "
        f"{_fmt3(np.interp(t_on + np.array([0.5, 1.0, 1.5]), r.t, r.side_slip_deg), '{:+.2f}')}"
        f" deg; max horizontal CoM acceleration {a_cg / (0.1 * G):.2f} mu g"
    )
    print(
        "   real RWD car: full throttle in a turn on ice swings the tail out: side slip grows "
        "to a spin unless countersteered"
    )
    return {"side_slip_max": abs(ss[i_max]), "v_lat_max": np.abs(vl).max()}


EXPERIMENTS: dict[str, Callable[[], object]] = {
    "smoothness": smoothness,
    "traction": traction,
    "turn": steady_turn,
    "ice-throttle": ice_throttle,
    "ice-brake": lambda: brake(0.1, 8.0),
    "dry-brake": lambda: brake(0.9, 20.0),
    "ice-pulse": lambda: steer_pulse(0.1),
    "dry-pulse": lambda: steer_pulse(0.9),
    "ice-turn": ice_in_turn,
    "power-oversteer": power_oversteer,
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--only", nargs="*", choices=sorted(EXPERIMENTS), default=None)
    args = p.parse_args()
    t0 = time.perf_counter()
    for name in args.only or EXPERIMENTS:
        EXPERIMENTS[name]()
    print(f"\n[{time.perf_counter() - t0:.0f} s wall in total]")


if __name__ == "__main__":
    main()
