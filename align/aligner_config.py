"""The aligner's model and options (:class:`AlignerConfig`) and its prior covariance.

Every sigma is the filter's belief about a sensor or the car, never the drawn truth: a
simulation maps its scenario onto these fields (``vehiclesim.pipeline.filter_config``), a
recorded log brings them in ``log.json``. SI units (rad, m, s) unless a name says
otherwise; lever arms are m-frame offsets from the rear axle centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from align import error_model as em
from align.earth import radii
from align.units import ARCMIN, DEG, G0


@dataclass(frozen=True)
class AlignerConfig:
    """Filter model and options; SI units (rad, m, s) unless the name says otherwise.

    Noise densities are root PSDs: ``gyro_arw`` rad/sqrt(s), ``accel_vrw`` m/s/sqrt(s).
    Lever arms are m-frame offsets from the rear-axle centre, m.
    """

    gyro_drift_sigma: float = 0.03 * DEG / 3600.0
    gyro_arw: float = 0.003 * DEG / 60.0
    accel_bias_sigma: float = 1e-4 * G0
    accel_vrw: float = 1e-5 * G0
    speed_noise: float = 0.1  # m/s, white, per speed sample
    speed_rate_hz: float = 50.0  # nominal, converts speed_noise into a PSD for the DR
    scale_factor_sigma: float = 1e-3
    scale_factor_tau: float = 300.0
    installation_sigma: float = 15.0 * ARCMIN
    attitude_sigma: tuple[float, float, float] = (DEG, DEG, DEG)
    position_sigma: float = 15.0
    velocity_sigma: float = 0.1
    attitude_difference_sigma: float = 2.0 * ARCMIN / 60.0  # 2 arcsec: same gyros
    # the non-holonomic constraint's own error (measured on the project's car, trajectory 1:
    # vertical 0.018 m/s of body bounce correlated over ~0.5 s plus a ride-pitch offset; in
    # turns the rear slip angle, see constraint_sigmas). Lateral: the rear axle's own
    # sideways velocity less the turn-slip model is only 0.001 to 0.005 m/s as white noise
    # at 10 Hz (8 drives of trajectories 1-3), but the filter's lateral channel carries a
    # further systematic error not yet found: at 0.006, with error-free sensors on
    # trajectory 1 (seed 101), east ended at 0.249' instead of 0.020', and over 12 drives
    # of trajectory 3 the up error grew to 2.4 times its sigma. 0.02 stays until it is.
    nhc_lateral_sigma: float = 0.02  # m/s
    nhc_vertical_sigma: float = 0.05  # m/s
    # The rear axle slides outwards in a turn by expected_slip_gain a_lat V, removed from
    # the constraint before the update like the squat. A property of the car: 0.0035
    # rad/(m/s^2) fitted to the truth of trajectory 2 (20 drives, seeds 101-120: 0.00354 to
    # 0.00358); 0 for a car without tyres (the analytic chassis source).
    nhc_expected_slip_gain: float = 0.0035
    # R's share of the turn: the spread of the slip about that model, s^2/m. On the dry
    # road it is small (the same 20 drives: 0.0044 m/s RMS in turns against 0.0038 on the
    # straights, i.e. 0.00013 per unit of omega_z V^2); the tyre's magic formula (C_y 1.3)
    # needs 10.7 % more slip angle than the linear model at half the friction limit, which a
    # wet or loose road reaches in the same turn: 10 % of the expected gain.
    nhc_slip_gain: float = 0.00035
    # Friction coefficient of the road the slip model assumes (dry asphalt): near it the
    # tyres need more slip angle than in proportion (the magic formula, tyre_slip_factor;
    # nhc_expected_slip_gain is its small-slip value: 0.00350 fitted with it to the truth of
    # trajectory 2, seeds 321-324, against 0.00357 with the linear tyre). Without it, a
    # nervous driver's 0.5 g recovery steering after a spin on trajectory 3 (seed 303) left
    # the constraint's lateral residual at 1.5 times its sigma (up to 4.5) and the heading
    # 28' off at a sigma of 5.4'. 0: the linear tyre.
    nhc_road_friction: float = 0.9
    # Body squat on the suspension: the chassis pitches by gain * a_forward (rad; a_forward
    # the specific force along the vehicle axis, m/s^2), so the constraint's vertical
    # velocity is -gain * a_forward * V, removed before the update. A property of the car:
    # 0.00366 and 0.00361 rad/(m/s^2) fitted to the truth of trajectories 1 and 2 (the
    # constant 0.6' ride pitch is left to alpha_x). pitch_gain adds the model's uncertainty.
    nhc_squat_gain: float = 0.0036
    nhc_pitch_gain: float = 0.001
    # The frame in which the constraint holds moves a little against the chassis (ride
    # pitch with the drive force and grade, slip-angle yaw): a random walk on alpha,
    # rad/sqrt(s), lets the filter follow it instead of blaming the SINS attitude.
    installation_random_walk: float = 0.0
    # alpha_y (rotation about the direction of motion) is unobservable: it reaches the
    # measurements only through small lever-arm terms, which then pick up model errors
    # (its estimate wandered 6-24' on the paper's trajectories). Off: it is not updated.
    estimate_alpha_y: bool = False
    baro_noise: float = 0.5  # m, white, per sample
    baro_bias_sigma: float = 0.0  # m, steady sigma of the bias (a Markov state)
    baro_bias_tau: float = 3600.0  # s, its correlation time
    r_imu_m: tuple[float, float, float] = (0.0, 1.35, 0.3)
    r_sensor_m: tuple[float, float, float] = (0.0, 2.5, 0.2)
    use_attitude_difference: bool = True
    use_velocity_difference: bool = True
    use_nhc: bool = True
    use_baro: bool = True
    gate_probability: float = 0.9999
    # A constraint rejected at every update for this long on a straight (the turn's slip
    # below the constraint's steady sigma) is not a slide, which yaws the car, but a
    # filter whose velocity is wrong and too sure of it (at the gate's 1e-4, 50 updates
    # in a row are impossible for a consistent filter): after a slide the SINS can keep
    # a lateral velocity error of 0.15 m/s with a sigma of 3 mm/s that no other
    # measurement corrects. The velocity covariance is then widened along what the
    # constraint sees until the innovation sits at one sigma, and the update applied.
    nhc_lockout_s: float | None = 5.0  # None: never
    # A slide breaks the constraint (the rear axle moves sideways) while the SINS, which
    # integrates the IMU, sees its sideways velocity grow: while that grows faster over
    # this window than the constraint's error and the filter's own uncertainty allow
    # (align.constraint_guard.SlideMonitor), the constraint is left out. The gate alone passes
    # a slow drift while the heading is uncertain (each 0.1 m/s then turned it by 28').
    slide_window_s: float | None = 1.0  # None: no monitor
    # The constraint's error is white at the update rate on dry roads (autocorrelation at
    # 0.1 s 0.03-0.12) but persists for 0.3-0.4 s when the tyres are in transient (the
    # recoveries after trajectory 3's spins, 0.60-0.88): its lateral variance is taken
    # times the AR(1) factor (1 + rho) / (1 - rho) of its own residuals over this many
    # updates (2 s; align.constraint_guard.correlation_factor), at most the max factor.
    nhc_correlation_updates: int = 20  # below 3: off
    nhc_correlation_max_factor: float = 25.0
    gating: bool = True  # False: every update is applied (its test ratio still reported)
    update_rate_hz: float = 10.0
    aiding: Literal["radar", "odometer"] = "radar"
    max_speed_step: float = 3.0  # m/s between consecutive speed samples: above, a spike
    max_speed: float = 100.0  # m/s
    # --- sensor faults -------------------------------------------------------------------
    # The IMU's measuring range: a sample with an increment beyond range * dt on any axis
    # is absurd, one at it (to 1 ppm) saturated; both are rejected ("imu_range") and
    # bridged like a one-sample gap. 400 deg/s and 16 g: typical full-scale ranges of
    # tactical FOG and automotive MEMS IMUs (gyros 300-500 deg/s, accelerometers 10-16 g).
    gyro_range: float = 400.0 * DEG  # rad/s
    accel_range: float = 16.0 * G0  # m/s^2
    # IMU gaps. The missing interval's process noise comes with the interval; the motion
    # the missing increments held is bridged with the next sample's rates, wrong by what
    # the body's angular acceleration and jerk did over the gap (1 sigma, ordinary road
    # driving): rotation 0.5 a T^2, velocity 0.5 j T^2 + g a T^3 / 6 (the tilt error's
    # gravity). max_imu_gap_s: 1 s gives 0.1 rad (5.7 deg) of attitude sigma, about the
    # coarse alignment's; at 2 s it would be 0.4 rad, outside the small-angle error model,
    # so a longer gap stops the alignment (ImuGapError).
    max_imu_gap_s: float = 1.0  # s
    gap_angular_accel: float = 0.2  # rad/s^2
    gap_jerk: float = 1.0  # m/s^3
    # Aiding dropout: a speed older than this (at least 2.5 sample intervals) is stale: the
    # DR coasts on the SINS speed along the vehicle axis (its position sigma grows by the
    # SINS velocity sigma) and the speed-based measurements wait for fresh data.
    speed_timeout_s: float = 0.5  # s


def initial_covariance(cfg: AlignerConfig, lat: float, h: float) -> np.ndarray:
    """P0 (26, 26). The DR starts from the SINS's attitude and position, so the phi and
    phi_D blocks (and the two position blocks) are fully correlated."""
    P = np.zeros((em.N_STATES, em.N_STATES))
    att = np.diag(np.square(cfg.attitude_sigma))
    for a in (em.PHI, em.PHI_D):
        for b in (em.PHI, em.PHI_D):
            P[a, b] = att
    R_M, R_N = radii(lat)
    sp = cfg.position_sigma
    pos = np.diag([(sp / (R_M + h)) ** 2, (sp / ((R_N + h) * math.cos(lat))) ** 2, sp**2])
    for a in (em.DPOS, em.DPOS_D):
        for b in (em.DPOS, em.DPOS_D):
            P[a, b] = pos
    P[em.DV, em.DV] = np.eye(3) * cfg.velocity_sigma**2
    P[em.EPS, em.EPS] = np.eye(3) * cfg.gyro_drift_sigma**2
    P[em.NABLA, em.NABLA] = np.eye(3) * cfg.accel_bias_sigma**2
    P[em.ALPHA, em.ALPHA] = np.eye(3) * cfg.installation_sigma**2
    P[em.I_DK, em.I_DK] = cfg.scale_factor_sigma**2
    P[em.I_BARO, em.I_BARO] = cfg.baro_bias_sigma**2
    # a tiny floor keeps Cholesky of S well defined with exactly correlated blocks
    return P + np.eye(em.N_STATES) * 1e-30
