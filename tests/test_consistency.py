"""Error-free sensors on a real PyBullet drive reproduce the truth (DESIGN.md section 3).

The full 600 s trajectory 2 check is ``scripts/check_consistency.py trajectory2``; here a
shortened trajectory 2 (its first turn, grades and speed changes) keeps CI fast.
"""

from __future__ import annotations

import pytest

from vehiclesim.analysis.consistency import navigation_consistency
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth.builder import TruthBuilder

# the thresholds over 600 s; a shorter drive must meet them with margin
SINS_ATTITUDE_ARCSEC = 10.0
SINS_VELOCITY_MPS = 0.02
SINS_POSITION_M = 1.0
DR_ATTITUDE_ARCSEC = 10.0


@pytest.fixture(scope="module")
def drive_rows():
    sc = with_overrides(load_scenario("trajectory2"), duration_s=60.0)
    sim = PhysicsSim(sc, sc.seed)
    builder = TruthBuilder(sc)
    rows = [builder.step(sim.settle())]
    for _ in range(int(sc.duration_s * sc.physics.rate_hz)):
        rows.append(builder.step(sim.step()))
    sim.close()
    return sc, rows


@pytest.mark.slow
def test_sins_and_dr_reproduce_a_pybullet_drive(drive_rows) -> None:
    sc, rows = drive_rows
    r = navigation_consistency(sc, rows)
    assert r.distance_km > 0.2  # the car really drove
    assert r.sins_attitude_arcsec < SINS_ATTITUDE_ARCSEC
    assert r.sins_velocity_mps < SINS_VELOCITY_MPS
    assert r.sins_position_m < SINS_POSITION_M
    assert r.dr_attitude_arcsec < DR_ATTITUDE_ARCSEC
    # DR drift comes only from constraint violations: small, but not zero on real tyres
    assert r.dr_position_m_per_km < 5.0


@pytest.mark.slow
def test_dr_position_sees_a_wrong_installation(drive_rows) -> None:
    # the same drive dead-reckoned with the yaw installation angle 20' off must drift
    # sideways by about 20' per unit distance (5.8 m/km), far above the baseline
    sc, rows = drive_rows
    right = navigation_consistency(sc, rows)
    wrong = with_overrides(sc, **{"sensors.imu.installation_arcmin": (3.0, 10.0, 25.0)})
    r = navigation_consistency(wrong, rows)
    assert r.dr_position_m_per_km - right.dr_position_m_per_km > 3.0
