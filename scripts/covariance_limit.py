"""Covariance-only analysis of the 26-state filter: what the information allows.

No noise and no errors are simulated: P is propagated with F and Qd built on the true
trajectory and updated with the H and R of the measurements the aligner uses
(attitude and velocity difference, non-holonomic constraint, baro) at 10 Hz, with the
paper's sensor grades (AlignerConfig defaults) at 34 deg N. Prints the 1-sigma of
phi E/N/U and alpha x/z at 600 s for trajectory 1 (straight) and the same with one
90-degree turn at 350 s.

    .venv/bin/python scripts/covariance_limit.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from align import array_measurements as am
from align import error_model as em
from align.aligner_config import AlignerConfig, initial_covariance
from align.constraint import constraint_sigmas
from align.dead_reckoning import DRState, imu_velocity_m_from_speed
from align.earth import geodetic_rates, gravity_n, omega_en_n, omega_ie_n
from align.kalman import correct
from align.measurements import Measurement
from align.rotations import rot_z
from align.strapdown import NavState
from align.units import ARCMIN, DEG

LAT0, H0 = 34.0 * DEG, 400.0
DURATION = 600.0
RATE = 10.0


def motion(t: float, turn: bool) -> tuple[float, float, float, float]:
    """(yaw, yaw rate, speed, acceleration): rest, 60 s to 15 m/s, straight (or a turn)."""
    t_start = 10.0
    acc = 15.0 / 60.0 if t_start <= t < t_start + 60.0 else 0.0
    speed = float(np.clip((t - t_start) * 15.0 / 60.0, 0.0, 15.0))
    rate, dur, t_turn = 0.05, (math.pi / 2) / 0.05, 350.0
    on = turn and t_turn <= t < t_turn + dur
    yaw = rate * float(np.clip(t - t_turn, 0.0, dur)) if turn else 0.0
    return yaw, (rate if on else 0.0), speed, acc


def run(turn: bool, cfg: AlignerConfig) -> dict[str, float]:
    r_i, r_s = np.array(cfg.r_imu_m), np.array(cfg.r_sensor_m)
    P = initial_covariance(cfg, LAT0, H0)
    noise = em.NoiseModel(
        cfg.gyro_arw,
        cfg.accel_vrw,
        cfg.scale_factor_sigma,
        cfg.scale_factor_tau,
        cfg.speed_noise / math.sqrt(cfg.speed_rate_hz),
    )
    Qc = em.Q_matrix(noise)
    dt = 1.0 / RATE
    lat, h = LAT0, H0
    C_b_m = np.eye(3)  # analysis about alpha = 0: H, F differ by O(alpha)
    for k in range(int(DURATION * RATE)):
        t = k * dt
        yaw, yaw_rate, speed, acc = motion(t, turn)
        C = rot_z(yaw)
        w_m = np.array([0.0, 0.0, yaw_rate])
        v_m = np.array([0.0, speed, 0.0]) + np.cross(w_m, r_i)
        v_n = C @ v_m
        # specific force of the IMU point (lever-arm centripetal term included)
        a_n = C @ (
            np.array([0.0, acc, 0.0])
            + np.cross(w_m, np.cross(w_m, r_i))
            + np.cross(w_m, np.array([0.0, speed, 0.0]))
        )
        w_ie, w_en = omega_ie_n(lat), omega_en_n(lat, h, v_n)
        f_n = a_n + np.cross(2 * w_ie + w_en, v_n) - gravity_n(lat, h)
        nav = NavState(t, C, v_n, lat, 0.0, h)
        dr = DRState(t, C, lat, 0.0, h)
        radar = speed + np.cross(w_m, r_s)[1]
        v_imu_m = imu_velocity_m_from_speed(radar, w_m, r_s, r_i)
        lever = em.lever_arm_alpha_partial(w_m, r_s, r_i)
        F = em.F_matrix(nav, dr, f_n, v_n, v_imu_m, radar, C_b_m.T, cfg.scale_factor_tau, lever)
        G = em.G_matrix(nav, dr, C_b_m.T)
        Phi, Qd = em.discretize(F, G @ Qc @ G.T, dt)
        P = Phi @ P @ Phi.T + Qd
        # the aligner's measurement model: velocity along track, constraint across it
        sig_lat, sig_vert = constraint_sigmas(
            yaw_rate,
            acc,
            speed,
            cfg.nhc_lateral_sigma,
            cfg.nhc_vertical_sigma,
            cfg.nhc_slip_gain,
            cfg.nhc_pitch_gain,
            cfg.nhc_road_friction,
        )
        vel = am.velocity_measurement(v_n, C, v_imu_m, radar, C_b_m.T, cfg.speed_noise, lever)
        nhc = am.nhc_measurement(C, v_n, C_b_m, w_m, r_i, 1.0)
        meas = [
            am.attitude_measurement(C, C, cfg.attitude_difference_sigma),
            am.velocity_noise_along_track(
                vel, C @ C_b_m.T, cfg.speed_noise, sig_lat, sig_vert, along_track_only=True
            ),
            Measurement(nhc.name, nhc.z, nhc.H, np.diag([sig_lat**2, sig_vert**2])),
            am.baro_measurement(h, h, cfg.baro_noise),
        ]
        x = np.zeros(em.N_STATES)
        for m in meas:
            P = correct(x, P, m.z * 0.0, m.H, m.R).P
        rates = geodetic_rates(lat, h, v_n)
        lat, h = lat + rates[0] * dt, h + rates[2] * dt
    s = np.sqrt(np.diag(P)) / ARCMIN
    return {"phi_E": s[0], "phi_N": s[1], "phi_U": s[2], "alpha_x": s[21], "alpha_z": s[23]}


def main() -> None:
    cfg = AlignerConfig()
    print(
        "1-sigma at 600 s, arcmin (34 deg N, paper sensor grades, constraint sigma "
        f"{cfg.nhc_lateral_sigma}/{cfg.nhc_vertical_sigma} m/s lateral/vertical, "
        "attitude-difference sigma "
        f"{cfg.attitude_difference_sigma / ARCMIN * 60:.1f} arcsec)"
    )
    print(f"{'trajectory':<22}{'phi_E':>8}{'phi_N':>8}{'phi_U':>8}{'alpha_x':>9}{'alpha_z':>9}")
    for name, turn in (("straight", False), ("90 deg turn at 350 s", True)):
        r = run(turn, cfg)
        print(
            f"{name:<22}{r['phi_E']:8.3f}{r['phi_N']:8.3f}{r['phi_U']:8.2f}"
            f"{r['alpha_x']:9.2f}{r['alpha_z']:9.2f}"
        )


if __name__ == "__main__":
    main()
