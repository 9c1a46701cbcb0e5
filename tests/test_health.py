"""Health signals (align.health): vibration metrics on synthetic increments, the test
ratio NIS / gate in the filter, and both carried into the summary and the recording."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rrc

from align import health
from align.kalman import chi2_quantile, correct
from vehiclesim.cli import format_results
from vehiclesim.output import paths as P
from vehiclesim.output.summary import longest_stretch_over
from vehiclesim.pipeline import loop as loop_module
from vehiclesim.pipeline import run_scenario
from vehiclesim.pipeline.session import AlignmentSession
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft

DT = 1.0 / 200.0


def _feed(vib: health.VibrationMetrics, dtheta: np.ndarray, dv: np.ndarray) -> None:
    for k in range(len(dtheta)):
        vib.update((k + 1) * DT, dtheta[k], dv[k])


# --- vibration metrics ----------------------------------------------------------------
def test_constant_rates_give_zero_high_frequency_metrics() -> None:
    vib = health.VibrationMetrics()
    n = 400
    _feed(vib, np.tile([0.01, -0.02, 0.03], (n, 1)) * DT, np.tile([0.5, 0.2, 9.8], (n, 1)) * DT)
    assert vib.values() == (0.0, 0.0, 0.0)
    assert vib.n == n - 1


def test_pure_coning_gives_the_analytic_coning_metric() -> None:
    # classical coning: half-angle a at frequency W; the body rate is
    # (-2 W sin^2(a/2), -W sin a sin Wt, W sin a cos Wt): a constant axial part and a
    # transverse part of constant length turning by W dt per sample
    a, W = 0.01, 2 * math.pi * 5.0
    t = np.arange(0, 801) * DT
    c = -2 * W * math.sin(a / 2) ** 2 * DT
    dtheta = np.c_[
        np.full(800, c), math.sin(a) * np.diff(np.cos(W * t)), math.sin(a) * np.diff(np.sin(W * t))
    ]
    vib = health.VibrationMetrics()
    _feed(vib, dtheta, np.zeros((800, 3)))
    rho = 2 * math.sin(a) * math.sin(W * DT / 2)  # transverse increment length
    chord = 2 * math.sin(W * DT / 2)  # |u_k - u_k-1| of the transverse unit vectors
    coning = math.hypot(c * rho * chord, rho**2 * math.sin(W * DT))
    coning_ref = float(np.linalg.norm(np.cross(dtheta[:-1], dtheta[1:]), axis=1).mean())
    assert coning == pytest.approx(coning_ref, rel=1e-9)  # the closed form
    assert vib.coning == pytest.approx(coning, rel=1e-9)
    assert vib.hf_delta_angle == pytest.approx(rho * chord, rel=1e-9)
    assert vib.hf_delta_velocity == 0.0


def test_vibration_sine_gives_the_expected_high_frequency_level() -> None:
    # 30 Hz vibration, 2 m/s^2 and 0.5 rad/s along z: the increments' sample-to-sample
    # differences are (4 B / w) sin^2(w dt / 2) cos(...); their mean magnitude 2/pi of it
    B_acc, B_gyro, f = 2.0, 0.5, 30.0
    w = 2 * math.pi * f
    t = np.arange(0, 4001) * DT
    integral = -np.diff(np.cos(w * t)) / w  # integral of sin(w t) over each interval
    dv = np.c_[np.zeros(4000), np.zeros(4000), 9.8 * DT + B_acc * integral]
    dtheta = np.c_[np.zeros(4000), np.zeros(4000), B_gyro * integral]
    vib = health.VibrationMetrics()
    _feed(vib, dtheta, dv)
    level = 4 / w * math.sin(w * DT / 2) ** 2 * 2 / math.pi
    assert vib.hf_delta_velocity == pytest.approx(B_acc * level, rel=0.02)
    assert vib.hf_delta_angle == pytest.approx(B_gyro * level, rel=0.02)
    assert vib.coning == 0.0  # all increments about one axis


def test_the_low_pass_is_ekf2s_recursion_at_its_time_constant() -> None:
    # EKF2: m = 0.99 m + 0.01 x per sample; the same with tau = -dt / ln(0.99)
    rng = np.random.default_rng(3)
    dtheta, dv = rng.normal(0, 1e-4, (300, 3)), rng.normal(0, 1e-2, (300, 3))
    vib = health.VibrationMetrics(tau_s=-DT / math.log(0.99))
    _feed(vib, dtheta, dv)
    m = None
    for k in range(1, 300):
        x = np.array(
            [
                np.linalg.norm(np.cross(dtheta[k - 1], dtheta[k])),
                np.linalg.norm(dtheta[k] - dtheta[k - 1]),
                np.linalg.norm(dv[k] - dv[k - 1]),
            ]
        )
        m = x if m is None else 0.99 * m + 0.01 * x
    np.testing.assert_allclose(vib.values(), m, rtol=1e-9)


def test_a_gap_or_a_bad_sample_does_not_count_as_vibration() -> None:
    vib = health.VibrationMetrics()
    vib.update(0.000, (1e-4, 0, 0), (0.05, 0, 0))
    assert all(math.isnan(v) for v in vib.values())  # nothing before the first pair
    vib.update(0.005, (1e-4, 0, 0), (0.05, 0, 0))
    vib.update(0.100, (5e-3, 0, 0), (1.0, 0, 0))  # after a gap: increments over 95 ms
    vib.update(0.105, (math.nan, 0, 0), (0.05, 0, 0))
    vib.update(0.110, (1e-4, 0, 0), (0.05, 0, 0))
    assert vib.values() == (0.0, 0.0, 0.0) and vib.n == 1
    with pytest.raises(ValueError, match="positive"):
        health.VibrationMetrics(tau_s=0.0)


def test_vibration_metrics_read_at_any_sample_are_those_of_stepping_each() -> None:
    """The samples wait for a read (or 1000 of them) and then run in one compiled pass:
    read after any sample, past the batch size and across a gap and a NaN, the metrics
    are bit for bit those of the per-sample kernel."""
    rng = np.random.default_rng(5)
    n = 2600
    t = np.cumsum(np.full(n, DT))
    t[1500:] += 0.2  # a gap
    dtheta, dv = rng.normal(0, 1e-3, (n, 3)), rng.normal(0, 0.05, (n, 3))
    dtheta[2000, 1] = math.nan
    vib, state = health.VibrationMetrics(), np.zeros(health._STATE_SIZE)
    state[health._T] = state[health._DT] = math.nan
    reads = set(rng.integers(0, n, 40).tolist()) | {0, 1, 999, 1000, 1001, 2000, n - 1}
    for k in range(n):
        vib.update(float(t[k]), dtheta[k], dv[k].tolist())  # arrays and lists alike
        health.vibration_step_f(state, float(t[k]), dtheta[k], dv[k], vib.tau_s)
        if k in reads:
            pairs = int(state[health._N])
            assert vib.n == pairs
            if pairs:
                assert vib.values() == tuple(state[health._CONING : health._HF_V + 1].tolist())
            else:
                assert all(math.isnan(v) for v in vib.values())
    assert vib.n > n - 10


# --- test ratio -----------------------------------------------------------------------
def test_test_ratio_is_nis_over_the_gate_and_above_one_when_rejected() -> None:
    x, P_ = np.zeros(2), np.eye(2)
    H, R = np.eye(2), np.eye(2) * 0.5
    gate = chi2_quantile(0.9999, 2)
    for z, accepted in (([0.3, -0.2], True), ([5.0, 4.0], False)):
        res = correct(x, P_, np.array(z), H, R, gate=gate)
        nis = float(np.sum(np.square(z)) / 1.5)
        assert res.nis == pytest.approx(nis)
        assert health.test_ratio(res.nis, gate) == res.nis / gate
        assert res.accepted is accepted
        assert (health.test_ratio(res.nis, gate) > 1.0) is (not accepted)


def test_longest_stretch_over_one() -> None:
    t = np.arange(10.0)
    r = np.array([0.2, 1.5, 2.0, np.nan, 1.1, 0.3, 1.2, 0.9, 1.4, 1.3])
    assert longest_stretch_over(t, r) == (4.0, 1.0)  # 1 .. 5 (NaN: no update, no end)
    assert longest_stretch_over(t, np.full(10, 0.4)) == (0.0, None)
    assert longest_stretch_over(t[:3], np.array([0.1, 0.2, 3.0])) == (0.0, 2.0)


# --- through the pipeline ---------------------------------------------------------------
DURATION_S = 8.0


@pytest.fixture(scope="module")
def tight_run(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A short analytic drive with a deliberately tight gate (probability 0.6), so that
    some updates are rejected; the session, every ratio the aligner computed and the
    outputs."""
    sc = with_overrides(
        load_scenario("smoke"), duration_s=DURATION_S, **{"alignment.gate_probability": 0.6}
    )
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0), yaw=ft.Profile(amp=0.2, freq_hz=0.05))
    sessions: list[AlignmentSession] = []
    calls: list[tuple[float, float, float]] = []

    class Spied(AlignmentSession):
        def __init__(self, *args, **kw) -> None:  # type: ignore[no-untyped-def]
            super().__init__(*args, **kw)
            sessions.append(self)

    ratio_of = health.test_ratio

    def spy(nis: float, gate: float) -> float:
        r = ratio_of(nis, gate)
        calls.append((nis, gate, r))
        return r

    mp = pytest.MonkeyPatch()
    mp.setattr(loop_module, "AlignmentSession", Spied)
    mp.setattr(health, "test_ratio", spy)  # InnovationStats.add calls it
    out = tmp_path_factory.mktemp("health")
    try:
        summary = run_scenario(
            sc,
            seed=5,
            out_dir=out,
            record=True,
            chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
        )
    finally:
        mp.undo()
    return sessions[0], calls, out, summary


def test_the_filter_keeps_nis_over_gate_and_counts(tight_run) -> None:  # type: ignore[no-untyped-def]
    session, calls, _, _ = tight_run
    a = session.aligner
    gates = {chi2_quantile(0.6, m) for m in (1, 2, 3)}
    assert calls and all(g in gates and r == nis / g for nis, g, r in calls)
    assert sum(a.stats.test_ratio_n.values()) == len(calls)
    assert sum(a.stats.test_ratio_over_one.values()) == sum(r > 1 for *_, r in calls)
    assert sum(a.stats.test_ratio_over_half.values()) == sum(r > 0.5 for *_, r in calls)
    # over 1 is exactly what the gate rejected
    assert a.stats.test_ratio_over_one == a.stats.rejected and sum(a.stats.rejected.values()) > 0
    assert {nis for _, _, nis in a.stats.rejections} <= {nis for nis, _, r in calls if r > 1}
    # the ratios were computed from the NIS the filter reports (its mean per measurement)
    nis = a.estimate().nis
    assert sum(nis for nis, *_ in calls) == pytest.approx(
        sum(nis[k] * n for k, n in a.stats.test_ratio_n.items() if n), rel=1e-12
    )


def test_the_summary_has_the_health_section(tight_run) -> None:  # type: ignore[no-untyped-def]
    session, calls, out, summary = tight_run
    h = json.loads((out / "summary.json").read_text())["health"]
    assert h == summary["health"]
    a = session.aligner
    for name, r in h["test_ratio"].items():
        n = a.stats.test_ratio_n[name]
        assert r["updates"] == n > 0
        assert r["over_1_fraction"] == a.stats.rejected[name] / n
        assert 0.0 <= r["over_1_fraction"] <= r["over_0_5_fraction"] <= 1.0
        assert r["mean"] <= r["max"]
        assert r["longest_over_1_s"] >= 0.0
    assert any(r["longest_over_1_from_s"] is not None for r in h["test_ratio"].values())
    vib = h["vibration"]
    assert vib["time_constant_s"] == health.VIBRATION_TAU_S
    for key in ("coning_rad2", "hf_delta_angle_rad", "hf_delta_velocity_mps"):
        assert 0.0 < vib[key]["mean"] <= vib[key]["max"]
    text = format_results(summary)
    assert "health: test ratio max" in text or "test ratio above 1 for" in text


def test_the_recording_holds_the_health_entities(tight_run) -> None:  # type: ignore[no-untyped-def]
    session, _, out, summary = tight_run
    store = rrc.RrdReader(out / "recording.rrd").stream().collect()
    for name in ("attitude", "velocity", "nhc", "baro"):
        entity = P.ratio_series(name)
        table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
        col = table[f"/{entity}:Scalars:scalars"]
        values = np.array([v[0] for v in col.filter(pa.compute.is_valid(col)).to_pylist()])
        assert len(values) == session.aligner.stats.test_ratio_n[name], name
        assert values.max() == pytest.approx(summary["health"]["test_ratio"][name]["max"])
    for entity in (
        f"{P.TEST_RATIO}/limit_normal",
        f"{P.TEST_RATIO}/limit_reject",
        f"{P.VIBRATION_CONING}/metric",
        f"{P.VIBRATION_HF_ANGLE}/metric",
        f"{P.VIBRATION_HF_VELOCITY}/metric",
    ):
        table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
        assert table.num_rows > 0, entity


def test_a_long_misfit_is_told_to_the_user() -> None:
    ratio = {
        "updates": 100,
        "max": 4.0,
        "mean": 1.0,
        "over_0_5_fraction": 0.4,
        "over_1_fraction": 0.2,
        "longest_over_1_s": 7.2,
        "longest_over_1_from_s": 120.3,
    }
    summary = {"scenario": "x", "health": {"test_ratio": {"nhc": ratio}, "vibration": {}}}
    text = format_results(summary)
    assert (
        "constraint test ratio above 1 for 7.2 s from t = 120.3 s: the model does not fit "
        "the data there"
    ) in text
    assert "health: test ratio max" not in text
    ratio["longest_over_1_s"] = 2.0
    line = [ln for ln in format_results(summary).splitlines() if ln.startswith("health:")]
    assert len(line) == 1 and "constraint 4.00" in line[0]


def test_covariance_health_is_the_correlation_matrix_s_and_its_floor_keeps_the_minimum() -> None:
    from vehiclesim.pipeline.session import covariance_health

    rng = np.random.default_rng(11)
    A = rng.normal(size=(26, 26)) * np.logspace(-8, 2, 26)  # states of very different units
    P = A @ A.T
    P[0, 1] += 1e-3 * math.sqrt(P[0, 0] * P[1, 1])  # an asymmetry of 1e-3 in correlation
    d = np.sqrt(np.diag(P))
    corr = P / np.outer(d, d)
    eig = np.linalg.eigvalsh(0.5 * (corr + corr.T))[0]
    asym, smallest = covariance_health(P)
    assert asym == pytest.approx(1e-3, rel=1e-9) and smallest == eig
    # a floor below the smallest eigenvalue stands for it; one above gives the eigenvalue
    assert covariance_health(P, eig - 1e-6 * abs(eig)) == (asym, eig - 1e-6 * abs(eig))
    assert covariance_health(P, eig + 1e-6 * abs(eig)) == (asym, eig)
    # a running minimum over a drift into indefiniteness: the same with and without
    plain, floored = math.inf, math.inf
    for k in range(12):
        Q = P.copy()
        Q[[2, 3], [3, 2]] = (1.0 - 0.3 * k) * math.sqrt(Q[2, 2] * Q[3, 3])  # rho 1 -> -2.3
        plain = min(plain, covariance_health(Q)[1])
        floored = min(floored, covariance_health(Q, floored)[1])
        assert floored == plain
    assert plain < -1.0  # the test did reach an indefinite matrix


def test_innovation_stats_count_ratios_rejections_and_mean_nis() -> None:
    stats = health.InnovationStats(("velocity", "nhc", "baro"))
    stats.add(1.0, "velocity", 2.0, 4.0, True)  # ratio 0.5: not over it
    stats.add(1.1, "velocity", 3.0, 4.0, True)  # 0.75
    stats.add(1.2, "velocity", 9.0, 4.0, False)  # 2.25: rejected
    stats.add(1.3, "nhc", 1.0, None, True)  # no gate: NIS counted, no test ratio
    assert stats.test_ratio_n == {"velocity": 3, "nhc": 0, "baro": 0}
    assert stats.test_ratio["velocity"] == 9.0 / 4.0 and math.isnan(stats.test_ratio["nhc"])
    assert stats.test_ratio_over_half == {"velocity": 2, "nhc": 0, "baro": 0}
    assert stats.test_ratio_over_one == {"velocity": 1, "nhc": 0, "baro": 0}
    assert stats.rejected == {"velocity": 1, "nhc": 0, "baro": 0}
    assert stats.rejections == [(1.2, "velocity", 9.0)]
    mean = stats.mean_nis()
    assert mean["velocity"] == 14.0 / 3.0 and mean["nhc"] == 1.0 and math.isnan(mean["baro"])
