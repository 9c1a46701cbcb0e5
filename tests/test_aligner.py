"""Aligner end to end on a noise-free analytic run, and its handling of faulty input.

The truth is a level car (rear-axle frame m) that waits, accelerates straight, then
turns; the IMU (with installation angles against m and lever arms) is generated from it
by the project's inverse strapdown (vehiclesim.sensors.imu), so the SINS reproduces it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from align.aligner import Aligner
from align.aligner_config import AlignerConfig
from align.earth import geodetic_rates
from align.messages import BaroSample, ImuSample, SpeedSample
from align.rotations import rot_z, rotation_matrix_from_rotvec, rotvec_from_rotation_matrix
from align.strapdown import NavState
from align.units import ARCMIN, DEG
from vehiclesim.sensors.imu import inverse_strapdown_step

IMU_HZ = 100
SPEED_EVERY = 2  # 50 Hz
R_IMU = np.array([0.0, 1.35, 0.3])
R_SENSOR = np.array([0.0, 2.5, 0.2])
ALPHA = np.array([3.0, 10.0, 5.0]) * ARCMIN
PHI0 = np.array([1.0, 1.0, 1.0]) * DEG
LAT0, LON0, H0 = 34.0 * DEG, 108.0 * DEG, 400.0


def _motion(t: float) -> tuple[float, float, float]:
    """(yaw, yaw rate, speed at the rear axle): rest, accelerate, straight, 90 deg turn."""
    speed = float(np.clip((t - 5.0) * 1.0, 0.0, 10.0))
    t_turn, rate, dur = 60.0, 0.05, (math.pi / 2) / 0.05
    yaw_rate = rate if t_turn <= t < t_turn + dur else 0.0
    yaw = 0.3 + rate * float(np.clip(t - t_turn, 0.0, dur))
    return yaw, yaw_rate, speed


def _truth(duration: float):
    """Truth at IMU times: list of (t, C_b_n, v_imu_n, lat, lon, h, radar speed)."""
    C_b_m = rotation_matrix_from_rotvec(ALPHA)
    n = round(duration * IMU_HZ) + 1
    out = []
    lat, lon, h = LAT0, LON0, H0
    v_prev = None
    for k in range(n):
        t = k / IMU_HZ
        yaw, yaw_rate, speed = _motion(t)
        C_m_n = rot_z(yaw)
        w_m = np.array([0.0, 0.0, yaw_rate])
        v_imu_n = C_m_n @ (np.array([0.0, speed, 0.0]) + np.cross(w_m, R_IMU))
        if v_prev is not None:
            rates = geodetic_rates(lat, h, 0.5 * (v_prev + v_imu_n))
            lat, lon, h = lat + rates[0] / IMU_HZ, lon + rates[1] / IMU_HZ, h + rates[2] / IMU_HZ
        v_prev = v_imu_n
        radar = speed + np.cross(w_m, R_SENSOR)[1]
        out.append((t, C_m_n @ C_b_m, v_imu_n, lat, lon, h, radar))
    return out


def _run(duration: float, cfg: AlignerConfig, tamper=None, at=None):
    """The aligner over ``duration`` s of :func:`_truth`; ``at``: (t, fn) calls fn(aligner)
    once the IMU time reaches t."""
    truth = _truth(duration)
    t0, C0, v0, lat0, lon0, h0, _ = truth[0]
    C_init = rotation_matrix_from_rotvec(-PHI0) @ C0
    nav0 = NavState(t0, C_init, v0.copy(), lat0 + 10.0 / 6.36e6, lon0, h0)
    al = Aligner(cfg, nav0)
    for k in range(1, len(truth)):
        a, b = truth[k - 1], truth[k]
        dth, dv = inverse_strapdown_step(
            a[1], b[1], a[2], b[2], a[3], b[3], a[5], b[5], b[0] - a[0]
        )
        msgs = [ImuSample(b[0], dth, dv)]
        if k % SPEED_EVERY == 0:
            msgs.insert(0, SpeedSample(b[0], b[6]))
        if k % 10 == 0:
            msgs.insert(0, BaroSample(b[0], b[5]))
        if tamper is not None:
            msgs = tamper(k, msgs)
        if at is not None and b[0] >= at[0]:
            at[1](al)
            at = None
        for m in msgs:
            if isinstance(m, ImuSample):
                al.on_imu(m)
            elif isinstance(m, SpeedSample):
                al.on_speed(m)
            else:
                al.on_baro(m)
    C_true = truth[-1][1]
    phi = -rotvec_from_rotation_matrix(al.nav.C_b_n @ C_true.T)
    return al, phi


# The truth here is a rigid body on its path: no tyres to slip in the turn, no suspension
# to squat, so the constraint's model of a real car's deviation is switched off (as the
# pipeline does for an analytic chassis).
RIGID = AlignerConfig(nhc_expected_slip_gain=0.0, nhc_squat_gain=0.0)


@pytest.fixture(scope="module")
def converged():
    return _run(150.0, RIGID)


@pytest.mark.slow
def test_noise_free_run_converges(converged) -> None:
    al, phi = converged
    est = al.estimate()
    # the target accuracy of fine alignment: 1 arcmin horizontal
    assert np.all(np.abs(phi[:2]) < 1.0 * ARCMIN), phi / ARCMIN
    # consistency: the error inside the filter's own 3 sigma on every axis
    assert np.all(np.abs(phi) < 3.0 * est.phi_sigma), (phi / ARCMIN, est.phi_sigma / ARCMIN)
    # heading is observable only through Earth rate and the turn (a common rotation of
    # SINS and DR is invisible to both measurement sets): in 150 s its sigma only
    # shrinks from 60' to about half (covariance analysis: 5.6' needs 600 s)
    assert est.phi_sigma[2] < 0.8 * PHI0[2]
    # observable installation angles x and z within 3 sigma of the truth
    for i in (0, 2):
        assert abs(est.alpha[i] - ALPHA[i]) < 3.0 * est.alpha_sigma[i] + 0.2 * ARCMIN
    assert sum(est.rejected.values()) == 0  # noise-free: nothing to reject
    assert not al.events


def test_faulty_input_is_reported_and_skipped() -> None:
    def tamper(k, msgs):
        if k == 500:  # NaN IMU sample
            return [
                ImuSample(m.t, m.dtheta_b * np.nan, m.dv_b) if isinstance(m, ImuSample) else m
                for m in msgs
            ]
        if k in (800, 801, 802):  # an IMU gap of 3 samples
            return [m for m in msgs if not isinstance(m, ImuSample)]
        if k == 1000:  # a duplicate IMU time stamp
            return msgs + [m for m in msgs if isinstance(m, ImuSample)]
        if k == 1500:  # speed spike
            return [
                SpeedSample(m.t, m.speed + 30.0) if isinstance(m, SpeedSample) else m for m in msgs
            ]
        return msgs

    al, _ = _run(25.0, AlignerConfig(), tamper)
    kinds = al.faults
    assert kinds.get("imu_nonfinite") == 1
    assert kinds.get("imu_gap") == 1
    assert kinds.get("imu_time") == 1
    assert kinds.get("speed_spike") == 1
    assert "imu_range" not in kinds
    # the four faults, and the sample after the NaN one bridged over it (its increment is
    # not lost: the next sample's rates cover both intervals)
    assert len(al.events) == 5
    assert sum("rejected IMU samples bridged" in text for _, text in al.events) == 1
    assert np.all(np.isfinite(al.nav.C_b_n))


@pytest.mark.parametrize("gating", [True, False])
def test_gating_counts_an_nhc_outlier(gating: bool) -> None:
    """A 1 m/s lateral jump of the SINS velocity is 20 NHC sigma: rejected and counted;
    without gating it is applied (no rejection) and its test ratio still reported."""
    # the jump comes from outside the filter: the slide monitor would call it a slide
    al, _ = _run(3.0, AlignerConfig(gating=gating, slide_window_s=None))
    nav = al.nav
    right_n = nav.C_b_n[:, 0]
    al.navigator.sins.correct(np.zeros(3), -1.0 * right_n, 0.0, 0.0, 0.0)  # v <- v + 1 m/s right
    n_before = al.stats.rejected["nhc"]
    for k in range(1, 11):
        t = nav.t + k / IMU_HZ
        al.on_imu(
            ImuSample(
                t,
                np.zeros(3)
                + nav.C_b_n.T
                @ np.array([0.0, 7.292115e-5 * math.cos(LAT0), 7.292115e-5 * math.sin(LAT0)])
                / IMU_HZ,
                nav.C_b_n.T @ np.array([0.0, 0.0, 9.7966]) / IMU_HZ,
            )
        )
    if not gating:
        assert al.stats.rejected["nhc"] == n_before == 0
        assert al.stats.test_ratio_over_one["nhc"] >= 1
        return
    assert al.stats.rejected["nhc"] == n_before + 1
    assert al.stats.rejections[-1][1] == "nhc" and al.stats.rejections[-1][2] > 100.0


@pytest.mark.parametrize("lockout_s", [5.0, None])
def test_a_constraint_locked_out_on_a_straight_recovers(lockout_s: float | None) -> None:
    """After a slide the SINS can keep a lateral velocity error the filter is sure of, and
    then every constraint update is rejected: nothing else observes the lateral velocity
    (the velocity difference keeps its along-track row). 0.15 m/s injected at 35 s on the
    straight (as slip-side seed 101 held from 450 s): after 5 s of rejections the
    velocity covariance is widened once and the constraint brings the error back; with
    the recovery off it stays, every update rejected."""
    duration = 50.0

    def lateral_error(al: Aligner) -> float:
        """The SINS's sideways velocity in its own vehicle frame (what the constraint
        sees; the truth's is 0 on the straight), m/s."""
        C_b_m = rotation_matrix_from_rotvec(ALPHA)
        return float((C_b_m @ al.nav.C_b_n.T @ al.nav.v_n)[0])

    def slide_left_over(al: Aligner) -> None:
        al.navigator.sins.correct(np.zeros(3), -0.15 * al.nav.C_b_n[:, 0], 0.0, 0.0, 0.0)

    # the error is injected as a jump, which the slide monitor would (rightly) call a
    # slide for its first seconds: off, so that the lock-out alone is measured (the
    # constraint's correlation factor stays on: on a straight it must not act)
    cfg = replace(RIGID, nhc_lockout_s=lockout_s, slide_window_s=None)
    al, _ = _run(duration, cfg, at=(35.0, slide_left_over))
    if lockout_s is None:
        assert al.constraint_events["lockouts"] == 0
        assert al.stats.rejected["nhc"] >= 10 * (duration - 35.0) - 2
        assert abs(lateral_error(al)) > 0.1
        return
    assert al.constraint_events["lockouts"] == 1 and not al.faults
    (t_event, text), *_ = [e for e in al.events if "constraint rejected" in e[1]]
    assert 40.0 <= t_event <= 40.5, t_event
    assert "on a straight" in text
    assert al.stats.rejected["nhc"] <= 10 * 5.0 + 5
    assert abs(lateral_error(al)) < 0.01, lateral_error(al)


@pytest.mark.slow
def test_compiled_filter_matches_numpy_reference(monkeypatch) -> None:
    """The numba kernels (structured predict, O(n^2 m) Joseph) against the numpy
    reference path (em.discretize, Phi P Phi^T, kalman.correct), same input stream with
    a speed spike and a turn: same estimates, sigmas, NIS and counts."""
    from align import kalman

    if not kalman.COMPILED:
        pytest.skip("numba switched off: only the reference path exists")

    def tamper(k, msgs):  # the same NHC outlier in both runs: gating must agree
        if k == 1200:
            return [
                SpeedSample(m.t, m.speed + 2.5) if isinstance(m, SpeedSample) else m for m in msgs
            ]
        return msgs

    cfg = AlignerConfig(gate_probability=0.99)  # a tight gate rejects some samples
    fast, _ = _run(70.0, cfg, tamper)
    monkeypatch.setattr(kalman, "COMPILED", False)
    ref, _ = _run(70.0, cfg, tamper)
    a, b = fast.estimate(), ref.estimate()
    # ~1e-16 per operation, a closed loop of 700 updates: 1e-9 relative is the contract
    rel = 1e-9
    for name in ("phi_sigma", "alpha", "alpha_sigma", "eps", "eps_sigma", "nabla", "nabla_sigma"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=rel, atol=rel * np.max(np.abs(y)), err_msg=name)
    assert a.dK == pytest.approx(b.dK, rel=rel)
    np.testing.assert_allclose(fast.P, ref.P, rtol=0, atol=rel * np.max(np.abs(ref.P)))
    np.testing.assert_allclose(fast.nav.C_b_n, ref.nav.C_b_n, rtol=0, atol=rel)
    assert a.rejected == b.rejected and sum(a.rejected.values()) > 0
    for k in a.nis:
        # NIS is dimensionless, gates are ~7..20: 1e-6 absolute; relative would fail on a
        # noise-free measurement whose innovation is rounding noise (NIS ~1e-7)
        assert a.nis[k] == pytest.approx(b.nis[k], rel=1e-9, abs=1e-6), k


def test_navigator_records_are_the_dataclass_fields() -> None:
    """The kernels' records are built from the dataclasses: one named field each."""
    from dataclasses import fields

    from align.dead_reckoning import DrParams, DrRecord
    from align.navigator import Compensation, Interval
    from align.strapdown import SinsRecord
    from compiled import record_dtype

    for cls in (SinsRecord, DrRecord, DrParams, Compensation, Interval):
        dt = record_dtype(cls)
        assert dt.names == tuple(f.name for f in fields(cls))
        assert all(dt[n].base == np.float64 for n in dt.names)
    assert record_dtype(SinsRecord)["C"].shape == (9,)


def test_navigator_step_is_sins_and_dr_on_compensated_increments() -> None:
    """Navigator.step = Strapdown.propagate + DeadReckoning.propagate on the increments
    minus the compensation; correct() feeds x back and zeroes it; snapshots are copies."""
    from align.dead_reckoning import DeadReckoning, DRState, transport_turn_bound
    from align.navigator import Navigator
    from align.strapdown import Strapdown

    nav0 = NavState(0.0, rot_z(0.3), np.array([1.0, 2.0, 0.0]), LAT0, LON0, H0)
    navigator = Navigator(nav0, R_SENSOR, R_IMU)
    sins = Strapdown(nav0)
    dr = DeadReckoning(DRState(0.0, nav0.C_b_n, LAT0, LON0, H0), np.eye(3), R_SENSOR, R_IMU)
    rng = np.random.default_rng(3)
    for k in range(1, 50):
        t = 0.01 * k
        a, u = rng.normal(scale=1e-4, size=3), np.array([0.0, 0.02, 9.8 * 0.01])
        navigator.step(t, *a.tolist(), *u.tolist(), 5.0)
        sins.propagate(t, a, u)
        dr.propagate(t, a, 5.0)
    assert navigator.interval == pytest.approx(0.49)
    np.testing.assert_array_equal(navigator.nav.C_b_n, sins.state.C_b_n)
    np.testing.assert_array_equal(navigator.nav.v_n, sins.state.v_n)
    assert navigator.dr_state.lat == dr.state.lat and navigator.dr_state.h == dr.state.h
    dv_n = sins.state.v_n - dr.v_n
    assert dv_n[:2].any()  # the SINS accelerates, the DR holds 5 m/s
    assert navigator.dr_turn_bound(0.1) == tuple(
        transport_turn_bound(dv_n, sins.state.lat, sins.state.h, 0.1).tolist()
    )
    x = np.zeros(25)
    x[9:12] = 1e-6  # gyro drift residual
    x[24] = 1e-3
    navigator.correct(x)
    assert not x.any()
    comp = navigator.compensation
    np.testing.assert_array_equal(comp.eps, 1e-6)
    assert comp.dK == 1e-3
    comp.eps[:] = 0.0  # a snapshot: the navigator keeps its own
    assert navigator.compensation.eps[0] == 1e-6
    navigator.end_interval(0.5)
    assert navigator.interval == 0.0 and navigator.compensation.dK == 5e-4
