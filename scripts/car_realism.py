"""How the realistic car shakes, brakes and pulls away, measured in PyBullet.

    .venv/bin/python scripts/car_realism.py [--only psd engine gears abs steer tc jump]
        [--out DIR] [--seconds S]

Builds its scenarios as dicts (``vehiclesim.scenario.parse_scenario``), drives them in
PyBullet (``PhysicsSim`` + ``TruthBuilder``) and reads what an error-free IMU would
measure (``vehiclesim.sensors.imu.inverse_strapdown_step_f`` per physics step, averaged
over the 200 Hz IMU intervals):

psd   at a steady 15 m/s on ISO 8608 class B and C roads (unsprung wheels 40 kg) and on
      the default car (massless wheels, seeded waves), and standing still: power
      spectral densities of the vertical and lateral specific force and the pitch and
      roll rates, peaks marked (body 0.5-3 Hz, wheel hop 8-20 Hz), in ``psd.png``; RMS
      of the vertical specific force (mean removed) and of the rates.
engine idle standing and 15 m/s (smooth road and class B) with the powertrain on: PSDs
      with the 2nd and 4th engine orders marked (aliased where above the IMU's Nyquist)
      in ``engine_psd.png``, the RMS of each order at the IMU.
gears pulling away to 25 m/s: each gear change, engine speeds, the forward specific
      force before and its least during the torque interruption, the pitch rate.
steer a +3 deg road-wheel steer 0.3 s into a stop with the pedal floored, on a dry road
      and a wet one (mu 0.3), anti-lock brakes off and on, beside the same steer without
      braking: the peak yaw rate in its first 0.7 s (locked front wheels do not steer;
      later the driver's path keeping steers back).
abs   straight-line stops with the brake pedal floored, from 20 m/s on a dry road (mu
      0.9) and 12 m/s on ice (mu 0.1), with and without anti-lock brakes: mean
      deceleration over mu g, control cycles per second (pressure releases after a
      build-up, per wheel).
tc    a 0.6 throttle burst on ice at 12 m/s with the driver's throttle fade, the
      production traction control and none: peak and mean driven-wheel slip, peak yaw
      rate, speed gained.
jump  trajectory 3's kicker (0.3 m x 8 m at 15 m/s) with massless and unsprung wheels:
      air time, the largest one-step change of a wheel load and the peak forward and
      vertical specific force within 0.3 s of touchdown.

Takes about ten minutes with the defaults on a loaded machine.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from vehiclesim.physics.brake_control import APPLY, REAPPLY, RELEASE
from vehiclesim.physics.powertrain import RPM, state_fields
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.scenario import Scenario, parse_scenario
from vehiclesim.sensors.imu import inverse_strapdown_step_f
from vehiclesim.truth.builder import TruthBuilder

G = 9.80665
IMU_HZ = 200
REALISTIC = {
    "vehicle": {
        "unsprung_mass_kg": 40.0,
        "throttle_rate_per_s": 5.0,
        "brake_rate_per_s": 8.0,
    },
    "chassis_control": {"abs": True, "traction_control": "system"},
}


def scenario(
    name: str,
    duration_s: float,
    speed: list[tuple[float, float]],
    terrain: dict,
    extra: dict | None = None,
    events: list[dict] | None = None,
) -> Scenario:
    """A straight road heading north from a few dicts (schema: vehiclesim/scenario.py)."""
    return parse_scenario(
        {
            "name": name,
            "duration_s": duration_s,
            "route": {"segments": [{"length_m": 5000.0}]},
            "speed_profile": [{"t_s": t, "speed_mps": v} for t, v in speed],
            "terrain": terrain,
            "events": events or [],
            **(extra or {}),
        }
    )


def drive(sc: Scenario) -> dict[str, np.ndarray]:
    """Settle, drive the scenario; per physics step: t, forward speed, yaw rate, wheel
    loads, slips, contact, the ABS pressures; per IMU interval: t_imu, f_b (3,) m/s^2 and
    w_b (3,) rad/s of an error-free IMU."""
    sim = PhysicsSim(sc)
    builder = TruthBuilder(sc)
    dec = sc.physics.rate_hz // IMU_HZ
    keys = ("t", "v", "yaw_rate", "load", "slip", "contact", "p", "phase", "gear", "rpm")
    rec: dict[str, list] = {k: [] for k in keys}
    t_imu, f_imu, w_imu = [], [], []
    acc_f, acc_w, k = np.zeros(3), np.zeros(3), 0
    st = sim.settle()
    prev = builder.step(st)
    for _ in range(round(sc.duration_s * sc.physics.rate_hz)):
        st = sim.step()
        row = builder.step(st)
        dt = row.t - prev.t
        dth, dv = inverse_strapdown_step_f(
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
        acc_f += np.array(dv) / dt
        acc_w += np.array(dth) / dt
        k += 1
        if k == dec:
            t_imu.append(row.t)
            f_imu.append(acc_f / dec)
            w_imu.append(acc_w / dec)
            acc_f, acc_w, k = np.zeros(3), np.zeros(3), 0
        prev = row
        C = st.C_m_w
        w = st.wheels
        rec["t"].append(st.t)
        rec["v"].append(float(st.v_w @ C[:, 1]))
        rec["yaw_rate"].append(float(C[2] @ st.omega_wm_m))
        rec["load"].append(w.load.copy())
        rec["slip"].append(w.slip_ratio.copy())
        rec["contact"].append(w.in_contact.copy())
        ext = sim.ext
        rec["p"].append(ext.control["pressure"].copy() if ext is not None else np.zeros(4))
        rec["phase"].append(ext.control["phase"].copy() if ext is not None else np.zeros(4))
        pt = state_fields(ext.pt_state) if ext is not None else None
        rec["gear"].append(pt.gear if pt is not None else 0.0)
        rec["rpm"].append(pt.omega_e / RPM if pt is not None else 0.0)
    touched = sim.body_contact.steps_in_contact
    sim.close()
    out = {k: np.array(v) for k, v in rec.items()}
    out["body_contact_steps"] = np.array(touched)
    out["t_imu"], out["f_b"], out["w_b"] = np.array(t_imu), np.array(f_imu), np.array(w_imu)
    return out


def welch(x: np.ndarray, fs: float, nseg: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD (units^2 / Hz) by Welch's method: Hann segments, 50 % overlap."""
    x = x - x.mean()
    nseg = min(nseg, len(x))
    win = np.hanning(nseg)
    scale = 1.0 / (fs * (win @ win))
    segs = [x[i : i + nseg] for i in range(0, len(x) - nseg + 1, nseg // 2)]
    p = np.mean([np.abs(np.fft.rfft(win * s)) ** 2 for s in segs], axis=0) * scale
    p[1:-1] *= 2.0
    return np.fft.rfftfreq(nseg, 1.0 / fs), p


def peak(f: np.ndarray, p: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """(frequency Hz, PSD) of the largest PSD value in [lo, hi] Hz."""
    band = (f >= lo) & (f <= hi)
    i = np.flatnonzero(band)[np.argmax(p[band])]
    return float(f[i]), float(p[i])


# --------------------------------------------------------------------------- psd

CHANNELS = (
    ("vertical specific force f_z", "f_b", 2, "(m/s^2)^2/Hz"),
    ("lateral specific force f_x", "f_b", 0, "(m/s^2)^2/Hz"),
    ("pitch rate w_x", "w_b", 0, "(deg/s)^2/Hz"),
    ("roll rate w_y", "w_b", 1, "(deg/s)^2/Hz"),
)


def psd_cases(seconds: float) -> dict[str, Scenario]:
    ramp = [(0.0, 0.0), (10.0, 15.0), (10.0 + seconds, 15.0)]
    dur = 15.0 + seconds
    realistic = {"vehicle": {"unsprung_mass_kg": 40.0}}
    return {
        "class B, unsprung": scenario(
            "psd-b", dur, ramp, {"road_class": "B", "roughness_rms_m": 0.0}, realistic
        ),
        "class C, unsprung": scenario(
            "psd-c", dur, ramp, {"road_class": "C", "roughness_rms_m": 0.0}, realistic
        ),
        "default car (waves 6 mm)": scenario("psd-default", dur, ramp, {"roughness_rms_m": 0.006}),
        "standing, class B": scenario(
            "psd-idle", min(dur, 30.0), [(0.0, 0.0)], {"road_class": "B"}, realistic
        ),
    }


def run_psd(seconds: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    print(f"PSD at 15 m/s ({seconds:.0f} s after the speed is reached), IMU {IMU_HZ} Hz:")
    for label, sc in psd_cases(seconds).items():
        d = drive(sc)
        keep = d["t_imu"] > (15.0 if sc.speed_profile[-1].speed_mps > 0 else 2.0)
        parts = []
        for ax, (title, key, j, unit) in zip(axes.ravel(), CHANNELS, strict=True):
            x = d[key][keep, j]
            if key == "w_b":
                x = np.degrees(x)
            f, p = welch(x, IMU_HZ, 1024)
            ax.loglog(f[1:], p[1:], label=label, lw=1)
            if sc.speed_profile[-1].speed_mps > 0:
                fb, pb = peak(f, p, 0.5, 3.0)
                fw, pw = peak(f, p, 8.0, 20.0)
                ax.plot([fb, fw], [pb, pw], "kv", ms=5)
                ax.annotate(f"{fb:.1f} Hz", (fb, pb), fontsize=7)
                ax.annotate(f"{fw:.1f} Hz", (fw, pw), fontsize=7)
                parts.append(f"{title.split()[0]} body {fb:.2f} Hz, hop {fw:.1f} Hz")
            ax.set_title(title)
            ax.set_xlabel("Hz")
            ax.set_ylabel(unit)
            ax.grid(True, which="both", lw=0.3)
        fz = d["f_b"][keep, 2]
        rms = math.sqrt(float(np.var(fz)))
        rates = np.degrees(d["w_b"][keep]).std(axis=0)
        print(
            f"  {label:26s} RMS f_z {rms:.3f} m/s^2, f_x {d['f_b'][keep, 0].std():.3f} "
            f"m/s^2; rate RMS pitch {rates[0]:.3f} roll {rates[1]:.3f} yaw {rates[2]:.3f} "
            "deg/s"
        )
        for s in parts:
            print(f"    {s}")
    _save_psd(
        fig,
        axes,
        "Error-free IMU at 15 m/s and standing (markers: body and wheel-hop peaks)",
        out / "psd.png",
    )


# --------------------------------------------------------------------------- engine

POWERTRAIN = {"powertrain": {"enabled": True}}


def _with(extra: dict, more: dict) -> dict:
    out = {k: dict(v) for k, v in extra.items()}
    for k, v in more.items():
        out[k] = {**out.get(k, {}), **v}
    return out


def engine_cases(seconds: float) -> dict[str, tuple[Scenario, float]]:
    """Idle standing and a steady 15 m/s, with the engine (unsprung wheels), on a smooth
    road (the engine alone) and at 15 m/s on class B; (scenario, measuring start s)."""
    ramp = [(0.0, 0.0), (10.0, 15.0), (10.0 + seconds, 15.0)]
    dur = 15.0 + seconds
    car = _with({"vehicle": {"unsprung_mass_kg": 40.0, "throttle_rate_per_s": 5.0}}, POWERTRAIN)
    smooth = {"roughness_rms_m": 0.0}
    return {
        "idle, standing": (
            scenario("eng-idle", min(dur, 30.0), [(0.0, 0.0)], smooth, car),
            2.0,
        ),
        "15 m/s, smooth road": (scenario("eng-cruise", dur, ramp, smooth, car), 15.0),
        "15 m/s, class B": (
            scenario("eng-cruise-b", dur, ramp, {"road_class": "B", **smooth}, car),
            15.0,
        ),
    }


def _alias(f: float, fs: float) -> float:
    """Where a tone at f Hz appears in a spectrum sampled at fs."""
    f = f % fs
    return fs - f if f > fs / 2 else f


def run_engine(seconds: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    print(f"Engine vibration at the IMU ({IMU_HZ} Hz; error-free IMU):")
    for label, (sc, t0) in engine_cases(seconds).items():
        d = drive(sc)
        keep = d["t_imu"] > t0
        rpm = float(np.median(d["rpm"][d["t"] > t0]))
        gear = int(np.median(d["gear"][d["t"] > t0]))
        orders = {k: _alias(k * rpm / 60.0, IMU_HZ) for k in (2, 4)}
        parts = []
        for ax, (title, key, j, unit) in zip(axes.ravel(), CHANNELS, strict=True):
            x = d[key][keep, j]
            if key == "w_b":
                x = np.degrees(x)
            f, p = welch(x, IMU_HZ, 1024)
            line = ax.semilogy(f[1:], p[1:], label=f"{label} ({rpm:.0f} rpm)", lw=1)[0]
            for k, fk in orders.items():
                band = np.abs(f - fk) < 1.5
                pk = float(p[band].max())
                ax.plot([fk], [pk], "v", color=line.get_color(), ms=6)
                ax.annotate(f"{k}.", (fk, pk), fontsize=7)
                # the tone's RMS: its power over the bins around it (Hann: a few bins)
                rms = math.sqrt(float(np.sum(p[band])) * (f[1] - f[0]))
                u = "deg/s" if key == "w_b" else "m/s^2"
                parts.append(f"{title}: order {k} at {fk:.1f} Hz, RMS {rms:.3g} {u}")
            ax.set_title(title)
            ax.set_xlabel("Hz")
            ax.set_ylabel(unit)
            ax.grid(True, which="both", lw=0.3)
        fz = d["f_b"][keep, 2]
        rates = np.degrees(d["w_b"][keep]).std(axis=0)
        f4 = 4 * rpm / 60
        alias = f", aliased to {orders[4]:.1f} Hz" if f4 > IMU_HZ / 2 else ""
        print(
            f"  {label:20s} gear {gear}, {rpm:.0f} rpm (2nd order {2 * rpm / 60:.1f} Hz, 4th "
            f"{f4:.1f} Hz{alias}): "
            f"RMS f_z {np.std(fz):.3f}, f_x {d['f_b'][keep, 0].std():.3f}, f_y "
            f"{d['f_b'][keep, 1].std():.3f} m/s^2; rates pitch {rates[0]:.3f} roll "
            f"{rates[1]:.3f} yaw {rates[2]:.3f} deg/s"
        )
        for s_ in parts:
            print(f"    {s_}")
    _save_psd(
        fig,
        axes,
        "Engine at idle and at 15 m/s (markers: 2nd and 4th engine orders)",
        out / "engine_psd.png",
    )


def _save_psd(fig: Any, axes: Any, title: str, path: Path) -> None:
    """Legend, title and layout of a PSD figure, written to ``path``."""
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"  wrote {path}")


def run_gears(seconds: float) -> None:
    """Pulling away to 25 m/s at 0.15 g (the driver's pedal), the gear changes."""
    sc = scenario(
        "gears",
        min(30.0, 8.0 + seconds),
        [(0.0, 0.0), (3.0, 0.0), (20.0, 25.0), (30.0, 25.0)],
        {"roughness_rms_m": 0.0},
        _with({"vehicle": {"unsprung_mass_kg": 40.0, "throttle_rate_per_s": 5.0}}, POWERTRAIN),
    )
    d = drive(sc)
    t, gear, rpm = d["t"], d["gear"], d["rpm"]
    fy = d["f_b"][:, 1]
    pitch = np.degrees(d["w_b"][:, 0])
    print("Pulling away at 1.5 m/s^2 to 25 m/s (automated 6-speed, torque interruption):")
    for k in np.flatnonzero(np.diff(gear) != 0):
        i0 = max(k - 60, 0)  # 0.15 s before the gear goes in (a quarter of the shift)
        before = (d["t_imu"] > t[i0] - 0.3) & (d["t_imu"] < t[i0] - 0.05)
        during = (d["t_imu"] > t[i0]) & (d["t_imu"] < t[i0] + 0.6)
        if not before.any() or not during.any():
            continue
        print(
            f"  {t[k]:5.2f} s gear {gear[k]:.0f} -> {gear[k + 1]:.0f}: {rpm[i0]:.0f} -> "
            f"{rpm[min(k + 120, len(rpm) - 1)]:.0f} rpm; forward f_y {fy[before].mean():+.2f} "
            f"before, {fy[during].min():+.2f} at least during the shift; pitch rate "
            f"{pitch[during].min():+.2f}..{pitch[during].max():+.2f} deg/s"
        )


# --------------------------------------------------------------------------- abs


def run_abs(seconds: float) -> None:
    print("Straight-line stops, brake pedal floored at 2 s (pedal actuator 8 /s):")
    for mu, v0 in ((0.9, 20.0), (0.1, 12.0)):
        for abs_on in (False, True):
            extra = {
                "vehicle": {"unsprung_mass_kg": 40.0, "brake_rate_per_s": 8.0},
                "chassis_control": {"abs": abs_on},
            }
            dur = min(seconds, 2.0 + 1.3 * v0 / (mu * G))
            sc = scenario(
                "abs",
                dur + 20.0,
                [(0.0, 0.0), (18.0, v0)],
                {"mu": 0.9, "roughness_rms_m": 0.0, "patches": _ice(mu, v0)},
                extra,
                [{"t_s": 20.0, "duration_s": dur, "kind": "brake", "magnitude": 1.0}],
            )
            d = drive(sc)
            on = (d["t"] > 20.4) & (d["t"] < 20.0 + dur) & (d["v"] > 1.0)
            t, v = d["t"][on], d["v"][on]
            a = -np.polyfit(t, v, 1)[0] if len(t) > 10 else math.nan
            f_cyc = _cycles_per_s(d["phase"][on], t) if abs_on and len(t) > 10 else 0.0
            locked = float(np.mean(d["slip"][on] < -0.9))
            print(
                f"  mu {mu:.1f} from {v0:.0f} m/s, ABS {'on ' if abs_on else 'off'}: mean "
                f"deceleration {a:.2f} m/s^2 = {a / (mu * G):.2f} mu g, wheels locked "
                f"{100 * locked:.0f} % of the time, control cycles {f_cyc:.1f} Hz "
                f"(mean of the four wheels), mean slip {d['slip'][on].mean():+.3f}"
            )


def peak_yaw_rate_after_steer(mu: float, v0: float, abs_on: bool, brake: bool) -> float:
    """Peak yaw rate (rad/s) in the first 0.7 s of a +3 deg road-wheel steer at 20.3 s, at
    ``v0`` m/s on a road of friction ``mu``, 0.3 s into a stop with the pedal floored (or
    with no brake); later the driver's path keeping steers back."""
    events = [{"t_s": 20.3, "duration_s": 1.0, "kind": "steer", "magnitude": 3.0}]
    if brake:
        events.append({"t_s": 20.0, "duration_s": 1.5, "kind": "brake", "magnitude": 1.0})
    sc = scenario(
        "steer",
        21.0,
        [(0.0, 0.0), (18.0, v0)],
        {"mu": 0.9, "roughness_rms_m": 0.0, "patches": _ice(mu, v0)},
        {
            "vehicle": {"unsprung_mass_kg": 40.0, "brake_rate_per_s": 8.0},
            "chassis_control": {"abs": abs_on},
        },
        events,
    )
    d = drive(sc)
    on = (d["t"] > 20.3) & (d["t"] < 21.0)
    return float(d["yaw_rate"][on].max())


def run_steer(seconds: float) -> None:
    print("Steering while braking: +3 deg road-wheel steer at 20.3 s; pedal floored at 20 s:")
    cases = (("no brake", False, False), ("ABS off", False, True), ("ABS on", True, True))
    for mu, v0 in ((0.9, 20.0), (0.3, 15.0)):
        peaks = [
            (label, math.degrees(peak_yaw_rate_after_steer(mu, v0, abs_on, brake)))
            for label, abs_on, brake in cases
        ]
        print(
            f"  mu {mu:.1f} at {v0:.0f} m/s, peak yaw rate: "
            + ", ".join(f"{label} {r:.1f} deg/s" for label, r in peaks)
        )


def _cycles_per_s(phase: np.ndarray, t: np.ndarray) -> float:
    """Control cycles per second per wheel: the entries into a pressure release from
    a build-up or a hold after a build-up (a second release in the same cycle, from
    the hold that follows the first, is not a new cycle)."""
    n = 0
    for i in range(phase.shape[1]):
        armed = False
        for ph in phase[:, i]:
            if ph == RELEASE and armed:
                n += 1
            armed = (armed and ph != RELEASE) or ph in (APPLY, REAPPLY)
    return n / phase.shape[1] / (t[-1] - t[0])


def _ice(mu: float, v0: float) -> list[dict]:
    """An icy stretch from where the stop starts (s of the profile at 20 s) to 400 m on."""
    if mu >= 0.9:
        return []
    s0 = 0.5 * v0 * 18.0 + 2.0 * v0
    return [{"s_start_m": s0 - 10.0, "s_end_m": s0 + 400.0, "mu": mu}]


# --------------------------------------------------------------------------- tc


def run_tc(seconds: float) -> None:
    print("Throttle 0.6 for 2 s on ice (mu 0.1) at 12 m/s:")
    for mode in ("driver", "system", "off"):
        s0 = 0.5 * 12.0 * 12.0 + 8.0 * 12.0
        sc = scenario(
            "tc",
            20.0 + min(seconds, 6.0),
            [(0.0, 0.0), (12.0, 12.0)],
            {
                "roughness_rms_m": 0.0,
                "patches": [{"s_start_m": s0 - 20.0, "s_end_m": s0 + 300.0, "mu": 0.1}],
            },
            {
                "vehicle": {"unsprung_mass_kg": 40.0, "throttle_rate_per_s": 5.0},
                "chassis_control": {"traction_control": mode},
            },
            [{"t_s": 20.0, "duration_s": 2.0, "kind": "throttle", "magnitude": 0.6}],
        )
        d = drive(sc)
        on = (d["t"] > 20.0) & (d["t"] < 22.5)
        rear = d["slip"][on][:, 2:]
        v = d["v"][on]
        print(
            f"  {mode:6s}: driven slip mean {rear.mean():.3f}, max {rear.max():.3f} (ice peak "
            f"~0.013); peak yaw rate {np.degrees(np.abs(d['yaw_rate'][on]).max()):.1f} "
            f"deg/s; speed {v[0]:.1f} -> {v.max():.1f} m/s"
        )


# --------------------------------------------------------------------------- jump


def run_jump(seconds: float) -> None:
    print("Kicker 0.3 m x 8 m at 15 m/s:")
    for label, extra in (("massless wheels", {}), ("unsprung 40 kg, TC", REALISTIC)):
        sc = scenario(
            "jump",
            25.0 + min(seconds, 5.0),
            [(0.0, 0.0), (10.0, 15.0)],
            {
                "roughness_rms_m": 0.0,
                "bumps": [{"s_m": 75.0 + 15.0 * 12.0, "height_m": 0.3, "length_m": 8.0}],
            },
            extra,
        )
        d = drive(sc)
        touched = d["body_contact_steps"]
        air = ~d["contact"].any(axis=1)
        if not air.any():
            print(f"  {label}: no air time")
            continue
        i_land = np.flatnonzero(air)[-1] + 1
        t_land = d["t"][min(i_land, len(d["t"]) - 1)]
        air_s = air.sum() / sc.physics.rate_hz
        near = (d["t_imu"] > t_land - 0.05) & (d["t_imu"] < t_land + 0.3)
        f = d["f_b"][near]
        dload = np.abs(np.diff(d["load"], axis=0)).max()
        slip_air = d["slip"][air][:, 2:]
        print(
            f"  {label:20s}: all wheels off {air_s:.2f} s; largest one-step load change "
            f"{dload / 1000:.1f} kN; after touchdown forward f_y {f[:, 1].min():+.1f}.."
            f"{f[:, 1].max():+.1f} m/s^2, vertical f_z up to {f[:, 2].max() / G:.1f} g; "
            f"driven-wheel slip in the air up to {slip_air.max():.2f}; body on the road "
            f"for {touched} steps"
        )


CASES = ("psd", "engine", "gears", "abs", "steer", "tc", "jump")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=CASES)
    ap.add_argument("--out", type=Path, default=Path("out/car-realism"))
    ap.add_argument("--seconds", type=float, default=60.0, help="measuring time per case")
    args = ap.parse_args(argv)
    todo = args.only or CASES
    if "psd" in todo:
        run_psd(args.seconds, args.out)
    if "engine" in todo:
        run_engine(args.seconds, args.out)
    if "gears" in todo:
        run_gears(args.seconds)
    if "abs" in todo:
        run_abs(args.seconds)
    if "steer" in todo:
        run_steer(args.seconds)
    if "tc" in todo:
        run_tc(args.seconds)
    if "jump" in todo:
        run_jump(args.seconds)


if __name__ == "__main__":
    main()
